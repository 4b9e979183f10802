"""Figures of docs/prey_predator.md from run directories (their metrics.csv).

    python docs/figures/prey_predator_plot.py DQN=RUN_DIR DDQN=RUN_DIR \
        follow=RUN_DIR

A RUN_DIR may be several comma-separated directories (one run per seed): their runs are pooled.
It writes docs/figures/prey_predator_{J,L}.png (``--prefix NAME``: NAME_{J,L}.png): the mean over runs per epoch (band: +- one std over
runs) of every labelled run directory, and the thesis's learning curve (the original code's)
(J at epochs 0/1/5/10/20 for DQN and DDQN, mean over 25 runs, as markers; its final J (e49) and L (e50) as
dotted lines; the original code's epoch-50 J and L on the environment we reproduce, dash-dotted). The x axis stops at epoch 10 while the runs are shorter.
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
ORIGINAL_J = {"DQN": [-542.8, -373.2, -324.7, -316.1, -274.5, -261.7],
              "DDQN": [-542.3, -372.1, -309.0, -289.1, -263.4, -271.1]}
ORIGINAL_FINAL_L = {"DQN": 181, "DDQN": 194}
# The original code's stored plots (out/prey_predator/{J,L}.tex) before the version with the thesis's figures, whose epoch 0
# matches our environment's (J about -560): epoch-50 J and L of 25 runs (docs/prey_predator.md).
ORIGINAL_SAME_ENV_FINAL = {"DQN": {"J": -290.8, "L": 235.7}, "DDQN": {"J": -282.7, "L": 220.1}}


def main(args: list[str]) -> None:
    prefix = "prey_predator"
    if len(args) >= 2 and args[0] == "--prefix":
        prefix, args = args[1], args[2:]
    if not args or any("=" not in a for a in args):
        raise SystemExit("usage: prey_predator_plot.py [--prefix NAME] LABEL=RUN_DIR [LABEL=RUN_DIR ...]")
    data = {a.split("=", 1)[0]: load(a.split("=", 1)[1]) for a in args}
    for key, ylabel in (("J", "J (discounted return, eval)"), ("L", "L (episode length, eval)")):
        fig, ax = plt.subplots(figsize=(6.4, 4.2))
        for label, d in data.items():
            line = plot_mean_band(ax, d, key, label)
            if key == "J" and label in ORIGINAL_J:
                ax.plot(ORIGINAL_EPOCHS[:-1], ORIGINAL_J[label][:-1], "x--", color=line.get_color(), alpha=0.7,
                        label=f"{label} original (25 runs)")
                ax.axhline(ORIGINAL_J[label][-1], color=line.get_color(), ls=":", alpha=0.7,
                           label=f"{label} original final (e49) {ORIGINAL_J[label][-1]}")
            if key == "L" and label in ORIGINAL_FINAL_L:
                ax.axhline(ORIGINAL_FINAL_L[label], color=line.get_color(), ls=":", alpha=0.7,
                           label=f"{label} original final (e50) {ORIGINAL_FINAL_L[label]}")
            if label in ORIGINAL_SAME_ENV_FINAL:
                v = ORIGINAL_SAME_ENV_FINAL[label][key]
                ax.axhline(v, color=line.get_color(), ls="-.", alpha=0.5,
                           label=f"{label} original code, our environment (e50) {v}")
        last = max(int(d["epoch"].max()) for d in data.values())
        ax.set_xlim(-0.3, max(10, last) + 0.5 if last < 20 else 50)
        ax.set_xlabel("epoch (1000 training episodes each)")
        ax.set_ylabel(ylabel)
        ax.set_title(f"prey-predator: {key}")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
        fig.tight_layout()
        fig.savefig(OUT / f"{prefix}_{key}.png", dpi=110)
        plt.close(fig)


if __name__ == "__main__":
    main(sys.argv[1:])
