"""Overlay the learning curves of several run directories (like thesis Fig. 4.2).

    python -m hcgl_torchrl.runtime.overlay outputs/ship_steering_small/<ts> outputs/..._flat_reps/<ts> \
        --metric J --out docs/figures/ship_small_J.png

Each directory's ``metrics.csv`` gives one curve (mean over runs, 95% confidence band of the mean
from Student's t with n - 1 degrees of freedom, as ``J.png``; no band where an epoch has one run);
its ``summary.json`` ``exp`` names it unless ``--labels`` are given.
"""
from __future__ import annotations

import argparse
import csv
import json
import math
from collections import defaultdict
from pathlib import Path

from .outputs import t_quantile

__all__ = ["read_curve", "overlay", "main"]


def read_curve(run_dir, metric: str = "J"):
    """``(epochs, mean, half_width_95)`` of ``metric`` over runs, from ``run_dir/metrics.csv``: the
    half-width is ``t_{0.975, n-1} * std / sqrt(n)`` (NaN, no band, for ``n = 1``)."""
    path = Path(run_dir) / "metrics.csv"
    if not path.is_file():
        raise FileNotFoundError(f"{run_dir}: no metrics.csv; give the run directory of a train.py run")
    by_epoch = defaultdict(list)
    with open(path) as f:
        rows = csv.DictReader(f)
        if metric not in (rows.fieldnames or []):
            raise ValueError(f"{path}: no column {metric!r}; columns are {rows.fieldnames}")
        for row in rows:
            by_epoch[int(row["epoch"])].append(float(row[metric]))
    epochs = sorted(by_epoch)
    mean, half = [], []
    for e in epochs:
        v = by_epoch[e]
        m = sum(v) / len(v)
        mean.append(m)
        if len(v) < 2:
            half.append(math.nan)
            continue
        sd = math.sqrt(sum((x - m) ** 2 for x in v) / (len(v) - 1))
        half.append(t_quantile(len(v) - 1) * sd / math.sqrt(len(v)))
    return epochs, mean, half


def _label(d) -> str:
    """The experiment's name from the run directory's ``summary.json`` (older run directories call
    it ``exp``), else the directory."""
    f = Path(d) / "summary.json"
    s = json.loads(f.read_text()) if f.is_file() else {}
    return str(s.get("name", s.get("exp", d)))


def overlay(run_dirs, out, metric="J", labels=None, title=None):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 3.8))
    for i, d in enumerate(run_dirs):
        epochs, mean, half = read_curve(d, metric)
        label = labels[i] if labels else _label(d)
        ax.plot(epochs, mean, label=label, lw=1.5)
        ax.fill_between(epochs, [m - h for m, h in zip(mean, half)], [m + h for m, h in zip(mean, half)], alpha=0.2)
    ax.set_xlabel("epoch")
    ax.set_ylabel(metric)
    if title:
        ax.set_title(title)
    ax.legend(fontsize=8)
    fig.tight_layout()
    Path(out).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=120)
    plt.close(fig)
    return out


def main(argv=None):
    p = argparse.ArgumentParser(description="Overlay learning curves of train.py run directories.")
    p.add_argument("run_dirs", nargs="+")
    p.add_argument("--metric", default="J", help="a metrics.csv column (J, L, or a learner statistic)")
    p.add_argument("--labels", nargs="*", default=None)
    p.add_argument("--title", default=None)
    p.add_argument("--out", required=True, help="PNG file to write")
    a = p.parse_args(argv)
    if a.labels and len(a.labels) != len(a.run_dirs):
        p.error(f"--labels: give one label per run directory ({len(a.run_dirs)}), got {len(a.labels)}")
    print(overlay(a.run_dirs, a.out, a.metric, a.labels, a.title))


if __name__ == "__main__":
    main()
