"""Figures of docs/ship_steering_big.md from run directories (their metrics.csv).

    python docs/figures/ship_big_plot.py HCGL=RUN_DIR Ghavamzadeh=RUN_DIR

writes docs/figures/ship_big_{J,L}.png (``--prefix NAME``: NAME_{J,L}.png): the mean over runs per epoch (band: +- one std over runs) of
every labelled run directory (the overlay of thesis Fig. 4.4), and the original code's learning curve
of the thesis (J at epochs 0/1/5/10/20/49) and final L as markers, once per method: beside the first
label whose first word is ``HCGL`` or ``Ghavamzadeh`` (``"HCGL, E=50"=RUN_DIR`` works).
"""
from __future__ import annotations

import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from run_metrics import load, plot_mean_band  # noqa: E402  (docs/figures is the script's folder)

OUT = Path(__file__).resolve().parent
ORIGINAL_EPOCHS = [0, 1, 5, 10, 20, 49]
ORIGINAL_J = {"HCGL": [-98.9, -97.9, -97.6, -96.0, -90.8, -87.5],
              "Ghavamzadeh": [-98.9, -98.0, -96.0, -94.7, -93.5, -92.9]}
ORIGINAL_FINAL_L = {"HCGL": 244, "Ghavamzadeh": 163}


def main(args: list[str]) -> None:
    prefix = "ship_big"
    if len(args) >= 2 and args[0] == "--prefix":
        prefix, args = args[1], args[2:]
    if not args or any("=" not in a for a in args):
        raise SystemExit("usage: ship_big_plot.py [--prefix NAME] LABEL=RUN_DIR [LABEL=RUN_DIR ...]")
    data = {a.rsplit("=", 1)[0]: load(a.rsplit("=", 1)[1]) for a in args}   # a label may hold "="
    for key, ylabel in (("J", "J (discounted return, eval)"), ("L", "L (episode length, eval)")):
        fig, ax = plt.subplots(figsize=(6.4, 4.2))
        shown = set()
        for label, d in data.items():
            line = plot_mean_band(ax, d, key, label)
            method = label.replace(",", " ").split()[0] if label.strip() else label
            if method in ORIGINAL_J and method not in shown:
                shown.add(method)
                if key == "J":
                    ax.plot(ORIGINAL_EPOCHS, ORIGINAL_J[method], "x--", color=line.get_color(), alpha=0.7,
                            label=f"{method} original")
                else:
                    ax.plot([49], [ORIGINAL_FINAL_L[method]], "x", color=line.get_color(), ms=8,
                            label=f"{method} original final")
        ax.set_xlabel("epoch (800 training episodes each)")
        ax.set_ylabel(ylabel)
        ax.set_title(f"Ship steering, big field: {key}")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
        fig.tight_layout()
        fig.savefig(OUT / f"{prefix}_{key}.png", dpi=110)
        plt.close(fig)


if __name__ == "__main__":
    main(sys.argv[1:])
