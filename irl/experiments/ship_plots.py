"""Figures of the ship IRL experiment: feature-expectation error against the number of trajectories
(thesis Fig. 5.12), time and memory per method, and trajectories of the imitators (Fig. 5.13)."""
from __future__ import annotations

from .plots import _plt, _png

__all__ = ["LABELS", "error_vs_count", "cost_vs_count", "trajectories"]

LABELS = {"some_irl": "SOME-IRL", "some_irl_hessian": "SOME-IRL Hessian", "some_irl_curvature": "SOME-IRL curvature",
          "csi": "CSI", "scirl": "SCIRL"}
COLORS = {"some_irl": "tab:blue", "some_irl_hessian": "tab:green", "some_irl_curvature": "tab:purple",
          "csi": "tab:red", "scirl": "tab:orange"}
MARKERS = {"some_irl": "o", "some_irl_hessian": "^", "some_irl_curvature": "D", "csi": "s", "scirl": "v"}


def error_vs_count(table, methods, counts, reference, title) -> bytes:
    """Mean error (line) and interquartile band per method; ``reference`` (the REINFORCE policy of the
    true reward) dashed."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(5.6, 3.6))
    for m in methods:
        rows = [(n, table[m][str(n)]) for n in counts if table[m][str(n)]["n"] > 0]
        if not rows:
            continue
        xs = [n for n, _ in rows]
        ax.plot(xs, [s["mean"] for _, s in rows], marker=MARKERS.get(m, "o"), color=COLORS.get(m), lw=1.4, ms=4,
                label=LABELS.get(m, m))
        ax.fill_between(xs, [s["q25"] for _, s in rows], [s["q75"] for _, s in rows], color=COLORS.get(m), alpha=0.15)
    ax.plot(counts, [reference[str(n)]["mean"] for n in counts], "k--", lw=1, label="REINFORCE on the true reward")
    ax.set_xscale("log")
    ax.set_xlabel("number of trajectories N")
    ax.set_ylabel("||Phi(imitator) - Phi(experts)||")
    ax.set_title(title, fontsize=9)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7)
    return _png(fig)


def cost_vs_count(timing, memory, methods, counts) -> bytes:
    """Wall time and peak memory of each method against ``N`` (log-log)."""
    plt = _plt()
    fig, axes = plt.subplots(1, 2, figsize=(8.4, 3.3))
    for m in methods:
        kw = dict(marker=MARKERS.get(m, "o"), color=COLORS.get(m), lw=1.3, ms=4, label=LABELS.get(m, m))
        axes[0].plot(counts, [timing[m][str(n)]["mean_s"] for n in counts], **kw)
        mem = [memory[m][str(n)]["peak_rss_mib"] for n in counts]
        if None not in mem:
            axes[1].plot(counts, [max(v, 1e-2) for v in mem], **kw)
    for ax, lab in zip(axes, ("time per data set (s)", "peak RSS above start (MiB)")):
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("number of trajectories N")
        ax.set_ylabel(lab)
        ax.grid(True, which="both", alpha=0.3)
    axes[0].legend(fontsize=7)
    fig.suptitle("Cost of reward recovery per method (one data set)", fontsize=9)
    return _png(fig)


def trajectories(experts, imitators: dict, env, title) -> bytes:
    """Experts' paths (grey) and each imitator's path on the field, with the gate."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(4.6, 4.6))
    for i, tr in enumerate(experts):
        ax.plot(tr[:, 0].numpy(), tr[:, 1].numpy(), color="0.65", lw=0.7, label="experts" if i == 0 else None)
    for m, tr in imitators.items():
        ax.plot(tr[:, 0].numpy(), tr[:, 1].numpy(), color=COLORS.get(m), lw=1.8, label=LABELS.get(m, m))
    (xs, ys), (xe, ye) = env.params.gate
    ax.plot([xs, xe], [ys, ye], "k-", lw=3, label="gate")
    lo, hi = env.params.field_low, env.params.field_high
    ax.set_xlim(lo - 5, hi + 5)
    ax.set_ylim(lo - 5, hi + 5)
    ax.plot([lo, hi, hi, lo, lo], [lo, lo, hi, hi, lo], "k:", lw=0.8)
    ax.set_aspect("equal")
    ax.set_xlabel("x")
    ax.set_ylabel("y")
    ax.set_title(title, fontsize=8)
    ax.legend(fontsize=6, loc="upper left")
    return _png(fig)
