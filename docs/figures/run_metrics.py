"""Shared loader of the figure scripts in docs/figures: a run directory's metrics.csv as arrays."""
from __future__ import annotations

import csv
from pathlib import Path

import numpy as np


def load(run_dir: str) -> dict[str, np.ndarray]:
    """metrics.csv -> {"epoch": [n], "J": [runs, n], "L": [runs, n]} (NaN where a run lacks an epoch)."""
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
