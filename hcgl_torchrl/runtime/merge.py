"""``python -m hcgl_torchrl.runtime.merge DIR1 DIR2 ... --out DIR``: run directories joined as one (docs/cluster.md).

The shards of a sharded experiment (``shard.count=K``, :mod:`~.shards`), or runs of one experiment
under other seeds (``-m seed=0,1``), each leave a run directory of their own.  The merge reads each
directory's ``config.yaml``, ``metrics.csv`` and ``summary.json`` and writes into ``--out`` one
``metrics.csv`` (the runs renumbered ``0 .. R-1``, in the order of (``seed``, ``shard.index``): a
K-shard experiment's runs keep their run index in the experiment), ``summary.json`` (as
``train.py`` writes it, over all runs, plus ``merged_from``), ``J.png`` / ``L.png`` and
``merge.json`` (each source, its seed and which merged runs it gave), with the writers of
:mod:`~.outputs`.

It refuses, with a one-line error naming the directory and the key, directories whose configs
differ in anything but ``seed``, ``shard.index`` and the runtime keys
(:data:`~.checkpoint.RUNTIME_KEYS`: ``threads``, ``progress``, ``device``, ``resume``...), two
directories whose runs overlap (the same generator seed: the same runs twice), a run that has not
finished (no ``summary.json``, or fewer epochs than the others), and an ``--out`` that is an
input, lies inside one or already holds files.  The inputs are only read.
The values are those of ``metrics.csv`` (6 significant digits); so are the summary's means.
"""
from __future__ import annotations

import argparse
import csv
import json
import math
import sys
from pathlib import Path

import torch
from omegaconf import OmegaConf

from .checkpoint import config_diff
from .outputs import RunDir
from .shards import job_seed, shard_of
from .trainer import EpochResult

__all__ = ["MergeError", "Source", "read_source", "merge", "main"]

#: Keys allowed to differ between merged directories (besides :data:`~.checkpoint.RUNTIME_KEYS`).
FREE_KEYS = ("seed", "shard.index")


class MergeError(ValueError):
    """Run directories that cannot be merged; the message is one line: which directory, what, the fix."""


class Source:
    """One input run directory: its config, per-epoch results and summary."""

    def __init__(self, path: Path, config: dict, history: list[EpochResult], summary: dict):
        self.path, self.config, self.history, self.summary = path, config, history, summary
        self.index, self.count = shard_of(config)
        self.seed = job_seed(config["seed"], self.index) if self.count > 1 else int(config["seed"])
        self.runs = len(history[0].J)


def _read_metrics(path: Path) -> list[EpochResult]:
    """``metrics.csv`` as one :class:`EpochResult` per epoch (J, L and each learner statistic per run)."""
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    if not rows or rows[0][:4] != ["run", "epoch", "J", "L"]:
        raise MergeError(f"{path} is not a metrics.csv of train.py (its header is {rows[0][:4] if rows else []}, "
                         f"expected run,epoch,J,L,...)")
    head, by_epoch = rows[0], {}
    for n, row in enumerate(rows[1:], start=2):
        if len(row) != len(head):
            raise MergeError(f"{path} line {n} has {len(row)} fields, the header {len(head)}: the file is damaged; "
                             f"rewrite it by resuming the run (resume=<run dir>)")
        by_epoch.setdefault(int(row[1]), []).append(row)
    out = []
    for epoch in sorted(by_epoch):
        rs = sorted(by_epoch[epoch], key=lambda r: int(r[0]))
        if [int(r[0]) for r in rs] != list(range(len(rs))):
            raise MergeError(f"{path}: epoch {epoch} has runs {[int(r[0]) for r in rs]}, not 0..{len(rs) - 1}")
        col = lambda i: torch.tensor([float(r[i]) for r in rs], dtype=torch.float64)  # noqa: E731
        stats: dict = {}
        for i, name in enumerate(head[4:], start=4):
            if any(r[i] != "" for r in rs):
                blk, k = name.split("/", 1)
                stats.setdefault(blk, {})[k] = torch.tensor([float(r[i]) if r[i] != "" else math.nan for r in rs],
                                                            dtype=torch.float64)
        out.append(EpochResult(epoch, col(2), col(3), stats))
    if not out:
        raise MergeError(f"{path} holds no epoch: the run has not finished its first evaluation")
    return out


def read_source(path) -> Source:
    """The :class:`Source` of run directory ``path``; :class:`MergeError` when a file is missing."""
    path = Path(path)
    need = {n: path / n for n in ("config.yaml", "metrics.csv", "summary.json")}
    if not path.is_dir():
        raise MergeError(f"{path} is not a directory: give the run directories train.py wrote")
    for name, p in need.items():
        if not p.is_file():
            hint = "the run has not finished: finish it with resume=" + str(path) if name == "summary.json" \
                else "is it a run directory of train.py?"
            raise MergeError(f"{path} has no {name} ({hint})")
    config = OmegaConf.to_container(OmegaConf.load(need["config.yaml"]), resolve=True)
    return Source(path, config, _read_metrics(need["metrics.csv"]), json.loads(need["summary.json"].read_text()))


def _leaves(d: dict, prefix: str = "") -> dict:
    out = {}
    for k, v in d.items():
        if isinstance(v, dict):
            out.update(_leaves(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = v
    return out


def _check(sources: list[Source], out: Path) -> None:
    first = sources[0]
    for s in sources[1:]:
        diff = [d for d in config_diff(first.config, s.config) if d.split(":", 1)[0] not in FREE_KEYS]
        if diff:
            key = diff[0].split(":", 1)[0]
            raise MergeError(f"{s.path}/config.yaml differs from {first.path}/config.yaml in `{key}` "
                             f"({diff[0].split(': ', 1)[1]}; {len(diff)} key(s) in all): only seed and shard.index "
                             f"may differ between merged runs")
    seen: dict[int, Path] = {}
    for s in sources:
        if s.seed in seen:
            raise MergeError(f"{s.path} and {seen[s.seed]} hold the same runs (generator seed {s.seed}"
                             f"{f', shard {s.index}' if s.count > 1 else ''}): give each shard once")
        seen[s.seed] = s.path
        if s.path.resolve() == out or out in s.path.resolve().parents or s.path.resolve() in out.parents:
            raise MergeError(f"--out {out} is {s.path} or inside or around it: write the merge to a new directory")
    epochs = [s.history[-1].epoch for s in sources]
    if len(set(epochs)) > 1:
        lo = sources[epochs.index(min(epochs))]
        raise MergeError(f"{lo.path}'s metrics.csv ends at epoch {min(epochs)}, another's at {max(epochs)}: finish it "
                         f"with resume={lo.path}")
    if out.exists() and any(out.iterdir()):
        raise MergeError(f"--out {out} already holds files: give a new or empty directory")


def _join(sources: list[Source]) -> list[EpochResult]:
    history = []
    for e in range(len(sources[0].history)):
        hs = [s.history[e] for s in sources]
        blocks = sorted({b for h in hs for b in h.learner_stats})
        stats = {}
        for b in blocks:
            keys = sorted({k for h in hs for k in h.learner_stats.get(b, {})})
            stats[b] = {k: torch.cat([h.learner_stats.get(b, {}).get(k, torch.full((len(h.J),), math.nan,
                                                                                   dtype=torch.float64))
                                      for h in hs]) for k in keys}
        history.append(EpochResult(hs[0].epoch, torch.cat([h.J for h in hs]), torch.cat([h.L for h in hs]), stats))
    return history


def merge(dirs, out) -> dict:
    """Merge the run directories ``dirs`` into the new directory ``out`` (module docstring); returns
    the merged summary."""
    from ..train import summary

    if len(dirs) < 1:
        raise MergeError("give at least one run directory to merge")
    out = Path(out).resolve()
    sources = sorted((read_source(d) for d in dirs), key=lambda s: (int(s.config["seed"]), s.index))
    _check(sources, out)
    history = _join(sources)
    first = sources[0]
    gammas = {s.summary.get("gamma") for s in sources}
    if len(gammas) > 1:
        raise MergeError(f"the summaries' gamma differ ({sorted(gammas, key=str)}): they are not runs of one "
                         f"experiment")
    cfg = OmegaConf.create({"name": first.config["name"], "runs": sum(s.runs for s in sources)})
    s = summary(cfg, history, sum(int(x.summary["env_steps"]) for x in sources),
                max(float(x.summary["wall_s"]) for x in sources), sum(float(x.summary["cpu_s"]) for x in sources),
                first.summary.get("gamma"))
    s["merged_from"] = [str(x.path) for x in sources]
    start, parts = 0, []
    for x in sources:
        parts.append({"dir": str(x.path), "seed": int(x.config["seed"]), "shard": {"index": x.index, "count": x.count},
                      "generator_seed": x.seed, "runs": [start, start + x.runs - 1]})
        start += x.runs
    missing = sorted(set(range(first.count)) - {x.index for x in sources}) if first.count > 1 else []
    rd = RunDir(out)
    rd.write_metrics(history)
    rd.write_summary(s)
    rd.write_text("merge.json", json.dumps({"sources": parts, "missing_shards": missing, "wall_s": "max over sources",
                                            "cpu_s": "sum over sources"}, indent=2) + "\n")
    rd.plot_curves(history, title=first.config["name"])
    return s


def main(argv=None) -> int:
    """Command line: merge, print one line per source and one for the result; a refused merge is one
    line on stderr and exit status 2."""
    p = argparse.ArgumentParser(prog="python -m hcgl_torchrl.runtime.merge",
                                description="Join run directories of one experiment (shards or seeds) into one.")
    p.add_argument("dirs", nargs="+", type=Path, help="run directories of train.py (each with config.yaml, "
                                                      "metrics.csv, summary.json)")
    p.add_argument("--out", type=Path, required=True, help="new directory for the merged outputs")
    a = p.parse_args(argv)
    try:
        s = merge(a.dirs, a.out)
    except MergeError as e:
        print(f"hcgl_torchrl.runtime.merge: {e}", file=sys.stderr)
        return 2
    info = json.loads((a.out / "merge.json").read_text())
    missing = info["missing_shards"]
    for x in info["sources"]:
        print(f"  runs {x['runs'][0]:>3}-{x['runs'][1]:<3} <- {x['dir']} (seed {x['seed']}, shard {x['shard']['index']}"
              f"/{x['shard']['count']}, generator seed {x['generator_seed']})")
    f = s["final"]
    print(f"{s['name']}: {s['runs']} runs merged into {a.out}: final J {f['J_mean']:.2f} +- {f['J_std']:.2f}, "
          f"L {f['L_mean']:.1f} (epoch {s['epochs']}){f'; missing shards {missing}' if missing else ''}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
