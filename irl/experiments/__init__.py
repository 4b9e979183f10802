"""The thesis's IRL experiments, run by ``python train.py +exp=irl_lqr`` / ``+exp=irl_nls`` / ``+exp=irl_ship``.

:func:`run` validates the ``irl`` config group, runs the sweep and only then writes the run
directory: ``config.yaml``, ``summary.json`` (see docs/irl.md) and the figures.  A bad config or a
failure part-way writes nothing.
"""
from __future__ import annotations

import json
import time
from pathlib import Path

import torch
from omegaconf import OmegaConf

from .config import check_irl_config as _check_lqr_nls


def check_irl_config(c: dict) -> None:
    """Raise ``ValueError`` naming the first bad key of the ``irl`` group ``c`` (a plain dict): the ship
    experiment's own checks (:func:`.ship.check_ship_config`) or those of the LQR / NLS."""
    if isinstance(c, dict) and c.get("experiment") == "ship":
        from .ship import check_ship_config

        return check_ship_config(c)
    if isinstance(c, dict) and c.get("experiment") == "unknown_policy":
        from .unknown_policy import check_unknown_policy_config

        return check_unknown_policy_config(c)
    return _check_lqr_nls(c)

__all__ = ["run", "report", "check_irl_config"]


def run(cfg, run_dir, log=print) -> dict:
    """Run the experiment of ``cfg.irl`` (a composed ``conf/config.yaml``) into ``run_dir``."""
    from hcgl_torchrl.io.files import atomic_write_bytes, atomic_write_text

    c = OmegaConf.to_container(cfg.irl, resolve=True)
    ship = isinstance(c, dict) and c.get("experiment") == "ship"
    check_irl_config(c)
    seed, threads = cfg.get("seed", 0), cfg.get("threads", 1)
    if not isinstance(seed, int) or not isinstance(threads, int) or threads < 1:
        raise ValueError(f"config keys `seed` = {seed!r} / `threads` = {threads!r} are not allowed: expected ints "
                         f"(threads >= 1)")
    torch.set_num_threads(threads)
    t0 = time.perf_counter()
    save = None
    if ship:
        from .ship import run_ship

        results, figures, save = run_ship(c, seed, log)
    else:
        if c["experiment"] == "lqr":
            from .lqr import run_lqr as runner
        elif c["experiment"] == "unknown_policy":
            from .unknown_policy import run_unknown_policy as runner
        else:
            from .nls import run_nls as runner
        results, figures = runner(c, seed, log)
    wall = time.perf_counter() - t0
    summary = {"name": cfg.get("name", f"irl_{c['experiment']}"), "experiment": c["experiment"], "seed": seed,
               "repetitions": c["repetitions"], "counts": c["counts"], "methods": c["methods"],
               "wall_s": round(wall, 2), "results": results, "settings": c}
    out = Path(run_dir)
    atomic_write_text(out / "config.yaml", OmegaConf.to_yaml(cfg, resolve=True))
    for name, png in figures.items():
        atomic_write_bytes(out / name, png)
    if save is not None:                      # ship: the largest data set as a replay-buffer folder
        from .ship_data import save_demonstrations

        summary["results"]["demonstrations"] = str(save_demonstrations(out / "transitions", *save))
    atomic_write_text(out / "summary.json", json.dumps(summary, indent=2) + "\n")
    return summary


def report(summary: dict) -> str:
    """A plain-text table of the mean error per method and count."""
    lines = [f"{summary['name']}: {summary['repetitions']} repetitions per count, {summary['wall_s']:.1f} s"]
    counts = summary["counts"]
    if summary["experiment"] == "unknown_policy":
        from .unknown_policy import report_lines

        return "\n".join(lines + report_lines(summary))
    if summary["experiment"] == "lqr":
        tables = [(f"{tag} ||omega - omega*||", p["mean_error"]) for tag, p in summary["results"]["problems"].items()]
    else:
        tables = [("feature-expectation error", summary["results"]["mean_feature_error"])]
    for title, tab in tables:
        lines.append(f"  {title}")
        lines.append("    " + f"{'N':<22}" + "".join(f"{n:>9d}" for n in counts))
        for m, vals in tab.items():
            lines.append("    " + f"{m:<22}" + "".join(f"{v:>9.4f}" if v is not None else f"{'-':>9}" for v in vals))
    if summary["experiment"] == "ship":
        res = summary["results"]
        lines.append("    " + f"{'theta_R (true reward)':<22}" + "".join(
            f"{res['theta_R_feature_error'][str(n)]['mean']:>9.4f}" for n in counts))
        lines.append(f"  time per data set (s) / peak RSS above start (MiB) at N = {counts[-1]}")
        for m in res["method_time_s"]:
            mem = res["method_memory"][m][str(counts[-1])]["peak_rss_mib"]
            lines.append("    " + f"{m:<22}" + f"{res['method_time_s'][m][str(counts[-1])]['mean_s']:>9.3f}"
                         + (f"{mem:>9.1f}" if mem is not None else f"{'-':>9}"))
    return "\n".join(lines)
