"""The thesis's IRL experiments, run by ``python train.py +exp=irl_lqr`` / ``+exp=irl_nls``.

:func:`run` validates the ``irl`` config group, runs the sweep and only then writes the run
directory: ``config.yaml``, ``summary.json`` (see docs/irl.md) and the figures.  A bad config or a
failure part-way writes nothing.
"""
from __future__ import annotations

import time
from pathlib import Path

import torch
from omegaconf import OmegaConf

from .config import check_irl_config

__all__ = ["run", "report", "check_irl_config"]


def run(cfg, run_dir, log=print) -> dict:
    """Run the experiment of ``cfg.irl`` (a composed ``conf/config.yaml``) into ``run_dir``."""
    from hcgl_torchrl.runtime.outputs import RunDir

    c = OmegaConf.to_container(cfg.irl, resolve=True)
    check_irl_config(c)
    seed, threads = cfg.get("seed", 0), cfg.get("threads", 1)
    if not isinstance(seed, int) or not isinstance(threads, int) or threads < 1:
        raise ValueError(f"config keys `seed` = {seed!r} / `threads` = {threads!r} are not allowed: expected ints "
                         f"(threads >= 1)")
    torch.set_num_threads(threads)
    t0 = time.perf_counter()
    if c["experiment"] == "lqr":
        from .lqr import run_lqr as runner
    else:
        from .nls import run_nls as runner
    results, figures = runner(c, seed, log)
    wall = time.perf_counter() - t0
    summary = {"exp": cfg.get("exp", f"irl_{c['experiment']}"), "experiment": c["experiment"], "seed": seed,
               "repetitions": c["repetitions"], "counts": c["counts"], "methods": c["methods"],
               "wall_s": round(wall, 2), "results": results, "settings": c}
    out = RunDir(Path(run_dir))
    out.write_text("config.yaml", OmegaConf.to_yaml(cfg, resolve=True))
    for name, png in figures.items():
        out.write_bytes(name, png)
    out.write_summary(summary)
    return summary


def report(summary: dict) -> str:
    """A plain-text table of the mean error per method and count."""
    lines = [f"{summary['exp']}: {summary['repetitions']} repetitions per count, {summary['wall_s']:.1f} s"]
    counts = summary["counts"]
    if summary["experiment"] == "lqr":
        tables = [(f"{tag} ||omega - omega*||", p["mean_error"]) for tag, p in summary["results"]["problems"].items()]
    else:
        tables = [("feature-expectation error", summary["results"]["mean_feature_error"])]
    for title, tab in tables:
        lines.append(f"  {title}")
        lines.append("    " + f"{'N':<22}" + "".join(f"{n:>9d}" for n in counts))
        for m, vals in tab.items():
            lines.append("    " + f"{m:<22}" + "".join(f"{v:>9.4f}" if v is not None else f"{'-':>9}" for v in vals))
    return "\n".join(lines)
