"""Shared loader of the figure scripts in docs/figures: a run directory's metrics.csv as arrays."""
from __future__ import annotations

import csv
from pathlib import Path

import numpy as np


def load(run_dirs: str) -> dict[str, np.ndarray]:
    """metrics.csv -> {"epoch": [n], "J": [runs, n], "L": [runs, n]} (NaN where a run lacks an epoch).

    ``run_dirs`` may name several directories separated by commas (one run per seed, ``seed=K``):
    their runs are stacked, and they must hold the same epochs.
    """
    dirs = run_dirs.split(",")
    parts = [_load_one(p) for p in dirs]
    for p, d in zip(dirs, parts):
        if not np.array_equal(d["epoch"], parts[0]["epoch"]):
            raise SystemExit(f"{p}: epochs {d['epoch'].min()}..{d['epoch'].max()} differ from those of "
                             f"{dirs[0]}; stack only finished runs of the same length")
    return {"epoch": parts[0]["epoch"], **{k: np.concatenate([d[k] for d in parts]) for k in ("J", "L")}}


def _load_one(run_dir: str) -> dict[str, np.ndarray]:
    rows = list(csv.DictReader(open(Path(run_dir) / "metrics.csv")))
    epochs = sorted({int(r["epoch"]) for r in rows})
    runs = sorted({int(r["run"]) for r in rows})
    out = {"epoch": np.array(epochs)}
    for key in ("J", "L"):
        a = np.full((len(runs), len(epochs)), np.nan)
        for r in rows:
            a[runs.index(int(r["run"])), epochs.index(int(r["epoch"]))] = float(r[key])
        out[key] = a
    return out


def plot_mean_band(ax, d: dict, key: str, label: str):
    """Plot the mean over runs of ``d[key]`` per epoch with a +- one-std band; returns the line."""
    m = d[key].mean(0)
    s = d[key].std(0, ddof=1) if d[key].shape[0] > 1 else 0 * m
    line, = ax.plot(d["epoch"], m, "-o", ms=3, label=f"{label} ({d[key].shape[0]} runs)")
    ax.fill_between(d["epoch"], m - s, m + s, color=line.get_color(), alpha=0.2)
    return line
