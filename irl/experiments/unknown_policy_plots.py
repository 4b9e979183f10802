"""Figures of :mod:`.unknown_policy` in the style of thesis Fig. 5.7: the error of SOME-IRL against the
number of trajectories, one panel per state dimension, one curve per policy model."""
from __future__ import annotations

from .plots import _plt, _png

__all__ = ["error_panels"]

_COLORS = {"diagonal": "black", 0: "tab:gray", 1: "tab:blue", 2: "tab:orange", 3: "tab:red", 4: "tab:purple",
           5: "tab:brown"}


def _label(policy) -> str:
    return "diagonal (true model)" if policy == "diagonal" else f"polynomial, degree {int(policy)}"


def error_panels(problems: dict, policies, method: str | None, pca, counts) -> bytes:
    """Mean ``||omega - omega*||`` (line) and interquartile band per policy model; ``method`` is
    ``some_irl_mle`` / ``some_irl_map``, or ``None`` for MLE (solid) against MAP (dashed)."""
    from .unknown_policy import variant_name

    plt = _plt()
    fig, axes = plt.subplots(1, len(problems), figsize=(max(4.6 * len(problems), 6.4), 3.4), squeeze=False)
    methods = ["some_irl_mle", "some_irl_map"] if method is None else [method]
    for ax, (tag, prob) in zip(axes[0], problems.items()):
        for policy in policies:
            for m in methods:
                v = prob["variants"].get(variant_name(policy, m, pca))
                rows = [(n, v["error"][str(n)]) for n in counts if v is not None and v["error"][str(n)]["n"] > 0]
                if not rows:
                    continue
                xs = [n for n, _ in rows]
                style = "--" if m == "some_irl_map" and method is None else "-"
                lab = _label(policy) + (f" ({m.removeprefix('some_irl_').upper()})" if method is None else "")
                ax.plot(xs, [s["mean"] for _, s in rows], style, marker="o", ms=3.5, lw=1.3,
                        color=_COLORS.get(policy), label=lab)
                ax.fill_between(xs, [s["q25"] for _, s in rows], [s["q75"] for _, s in rows],
                                color=_COLORS.get(policy), alpha=0.12)
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("number of trajectories N")
        ax.set_ylabel("||omega - omega*||")
        ax.set_title(f"{tag.upper()} LQR", fontsize=10)
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=7)
    proj = "no PCA" if pca is None else f"PCA {pca:g}"
    if method is None:
        title = f"SOME-IRL, MLE (solid) vs MAP (dashed) phase 1 ({proj}; thesis §5.2.2)"
    else:
        title = f"SOME-IRL, unknown policy model ({method.removeprefix('some_irl_').upper()}, {proj}; thesis Fig. 5.7)"
    fig.suptitle(title, fontsize=10)
    return _png(fig)
