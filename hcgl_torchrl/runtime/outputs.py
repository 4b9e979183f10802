"""Files of a run directory (docs/train.md, "Outputs"): metrics, summary, curves, diagram, checkpoints, transitions.

Every file is written to a temporary name and moved into place (:mod:`hcgl_torchrl.io.files`), so an
interrupted run never leaves a half-written file and never corrupts what an earlier epoch wrote.  The
``transitions/`` folder (and its checksum sidecar) is the format of :mod:`hcgl_torchrl.io.transitions`,
which ``irl/`` reads.
"""
from __future__ import annotations

import csv
import io
import json
from pathlib import Path

import torch

from ..io import transitions
from ..io.files import atomic_write_bytes, atomic_write_text
from . import checkpoint
from .checkpoint import CheckpointError

__all__ = ["RunDir", "CheckpointError", "t_band", "t_quantile"]

CHECKPOINT = "checkpoints/last.pt"


class RunDir:
    """The output folder of one run of ``train.py``."""

    def __init__(self, path):
        self.path = Path(path)
        self.path.mkdir(parents=True, exist_ok=True)

    # ------------------------------------------------------------------ metrics and summary
    def write_metrics(self, history) -> None:
        """``metrics.csv``: one row per (run, epoch): J, L and per-block learner statistics."""
        stat_cols = sorted({f"{blk}/{k}" for h in history for blk, s in h.learner_stats.items() for k in s})
        buf = io.StringIO()
        w = csv.writer(buf)
        w.writerow(["run", "epoch", "J", "L", *stat_cols])
        for h in history:
            for r in range(len(h.J)):
                row = [r, h.epoch, f"{float(h.J[r]):.6g}", f"{float(h.L[r]):.6g}"]
                for col in stat_cols:
                    blk, k = col.split("/", 1)
                    v = h.learner_stats.get(blk, {}).get(k)
                    if v is None:
                        row.append("")
                    else:
                        v = torch.as_tensor(v)
                        row.append(f"{float(v.reshape(-1)[r] if v.numel() > 1 else v):.6g}")
                w.writerow(row)
        atomic_write_text(self.path / "metrics.csv", buf.getvalue())

    def write_summary(self, summary: dict) -> None:
        atomic_write_text(self.path / "summary.json", json.dumps(summary, indent=2) + "\n")

    def write_text(self, name: str, text: str) -> None:
        atomic_write_text(self.path / name, text)

    def write_bytes(self, name: str, data: bytes) -> None:
        atomic_write_bytes(self.path / name, data)

    # ------------------------------------------------------------------ plots
    def plot_curves(self, history, title: str = "") -> None:
        """``J.png`` and ``L.png``: mean over runs and a 95% confidence band of the mean (:func:`t_band`)."""
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        epochs = [h.epoch for h in history]
        for name in ("J", "L"):
            vals = torch.stack([getattr(h, name).to(torch.float64) for h in history])  # [epochs, R]
            mean, half = vals.mean(1), t_band(vals, dim=1)
            fig, ax = plt.subplots(figsize=(5, 3.2))
            ax.plot(epochs, mean, lw=1.5)
            if half is not None:
                ax.fill_between(epochs, mean - half, mean + half, alpha=0.25)
            ax.set_xlabel("epoch")
            ax.set_ylabel(name)
            ax.set_title(f"{title} {name} (mean, 95% band, {vals.shape[1]} runs)".strip())
            fig.tight_layout()
            buf = io.BytesIO()
            fig.savefig(buf, format="png", dpi=110)
            plt.close(fig)
            atomic_write_bytes(self.path / f"{name}.png", buf.getvalue())

    # ------------------------------------------------------------------ checkpoints
    def save_checkpoint(self, content: dict) -> None:
        """``content`` (plain data, :mod:`~.checkpoint`) as ``checkpoints/epoch_NNNN.pt`` and
        ``checkpoints/last.pt``, each written to a temporary name and renamed."""
        data = checkpoint.encode(content)
        atomic_write_bytes(self.path / f"checkpoints/epoch_{content['epoch']:04d}.pt", data)
        atomic_write_bytes(self.path / CHECKPOINT, data)

    @staticmethod
    def load_checkpoint(run_dir, epoch: int | None = None, map_location="cpu") -> dict:
        """The checked content of the last checkpoint of ``run_dir`` or, with ``epoch``, of that
        epoch's (:func:`~.checkpoint.read`), its tensors on ``map_location``; :class:`CheckpointError`
        when it cannot be used."""
        return checkpoint.read(run_dir, epoch, map_location)

    # ------------------------------------------------------------------ transitions for irl/
    def save_transitions(self, batches, name: str = "transitions") -> Path | None:
        """The last evaluation epoch's steps ``[R, E, T]`` as the ``<name>/`` folder of
        :func:`hcgl_torchrl.io.transitions.save_transitions`: one row per environment step with
        ``run``/``env`` indices and the time kept in ``t``, plus the checksum sidecar, written under a
        temporary name and renamed into place; ``None`` when there are no batches."""
        return transitions.save_transitions(self.path / name, batches)

    def remove_stray_transitions(self, name: str = "transitions") -> bool:
        """Delete ``.<name>.tmp``, the folder a :meth:`save_transitions` killed before its rename
        leaves behind; returns whether there was one.  Called when a run is resumed."""
        return transitions.remove_stray(self.path / name)


def t_band(values: torch.Tensor, dim: int = -1, level: float = 0.95) -> torch.Tensor | None:
    """Half-width of the ``level`` confidence interval of the mean over ``dim`` (Student's t):
    ``t_{(1+level)/2, n-1} * std / sqrt(n)`` with the unbiased std of the ``n`` values; ``None`` for
    ``n = 1`` (no band).  With 2-5 runs the normal quantile 1.96 gives a band too narrow
    (t_{0.975, 2} = 4.30).  The quantile is ``scipy.special.stdtrit`` (what ``scipy.stats.t.ppf``
    computes, without importing ``scipy.stats``)."""
    n = values.shape[dim]
    if n < 2:
        return None
    return t_quantile(n - 1, level) * values.std(dim, unbiased=True) / n ** 0.5


def t_quantile(df: int, level: float = 0.95) -> float:
    """Two-sided ``level`` quantile of Student's t with ``df`` degrees of freedom, ``t_{(1+level)/2, df}``."""
    from scipy.special import stdtrit

    return float(stdtrit(df, 0.5 + level / 2))
