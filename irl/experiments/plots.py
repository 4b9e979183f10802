"""Figures of the IRL experiments in the style of thesis Fig. 5.3-5.10, rendered to PNG bytes (the
runner writes them with :func:`hcgl_torchrl.io.files.atomic_write_bytes` once everything succeeded)."""
from __future__ import annotations

import io

__all__ = ["error_vs_count", "reward_maps"]

_STYLE = {"some_irl": ("tab:blue", "o"), "girl": ("tab:red", "s"), "em_irl": ("tab:green", "^"),
          "some_irl_mle": ("tab:orange", "v"), "some_irl_map": ("tab:purple", "D"),
          "some_irl_hessian": ("tab:green", "^"), "some_irl_curvature": ("tab:purple", "D")}
LABELS = {"some_irl": "SOME-IRL", "girl": "GIRL", "em_irl": "EM-IRL", "some_irl_mle": "SOME-IRL (MLE)",
          "some_irl_map": "SOME-IRL (MAP)", "some_irl_hessian": "SOME-IRL Hessian",
          "some_irl_curvature": "SOME-IRL curvature"}


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _png(fig) -> bytes:
    buf = io.BytesIO()
    fig.tight_layout()
    fig.savefig(buf, format="png", dpi=110)
    _plt().close(fig)
    return buf.getvalue()


def error_vs_count(table: dict, methods, counts, title: str, ylabel: str) -> bytes:
    """Mean error (markers, line) and the interquartile range (band) against the number of
    trajectories, log x axis; ``table[method][str(N)]`` holds :func:`~.common.stats` dicts."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(5.2, 3.4))
    for m in methods:
        rows = [(n, table[m][str(n)]) for n in counts if table[m][str(n)]["n"] > 0]
        if not rows:
            continue
        color, marker = _STYLE.get(m, (None, "o"))
        xs = [n for n, _ in rows]
        ax.plot(xs, [s["mean"] for _, s in rows], marker=marker, color=color, lw=1.4, ms=4, label=LABELS.get(m, m))
        ax.fill_between(xs, [s["q25"] for _, s in rows], [s["q75"] for _, s in rows], color=color, alpha=0.18)
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("number of trajectories N")
    ax.set_ylabel(ylabel)
    ax.set_title(title, fontsize=10)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    return _png(fig)


def reward_maps(maps: dict, extent, title: str) -> bytes:
    """Heat maps of mean recovered reward functions (``maps[method] = [ny, nx]`` array), thesis Fig. 5.9."""
    plt = _plt()
    n = len(maps)
    fig, axes = plt.subplots(1, n, figsize=(2.9 * n, 2.9), squeeze=False)
    for ax, (m, z) in zip(axes[0], maps.items()):
        im = ax.imshow(z, origin="lower", extent=extent, cmap="viridis", aspect="equal")
        ax.set_title(LABELS.get(m, m), fontsize=9)
        ax.set_xlabel("x1")
        ax.set_ylabel("x2")
        fig.colorbar(im, ax=ax, fraction=0.046, pad=0.04)
    fig.suptitle(title, fontsize=10)
    return _png(fig)
