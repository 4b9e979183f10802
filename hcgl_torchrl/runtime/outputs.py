"""Files of a run directory (DESIGN §5): metrics, summary, curves, diagram, checkpoints, transitions.

Every file is written to a temporary name and moved into place (``os.replace``), so an interrupted
run never leaves a half-written file and never corrupts what an earlier epoch wrote.
"""
from __future__ import annotations

import csv
import io
import json
import os
from pathlib import Path

import cloudpickle
import torch

__all__ = ["RunDir", "CheckpointError", "load_transitions"]

CHECKPOINT = "checkpoints/last.pt"


class CheckpointError(RuntimeError):
    pass


def _atomic_write_bytes(path: Path, data: bytes) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "wb") as f:
        f.write(data)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


def _atomic_write_text(path: Path, text: str) -> None:
    _atomic_write_bytes(path, text.encode())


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
        _atomic_write_text(self.path / "metrics.csv", buf.getvalue())

    def write_summary(self, summary: dict) -> None:
        _atomic_write_text(self.path / "summary.json", json.dumps(summary, indent=2) + "\n")

    def write_text(self, name: str, text: str) -> None:
        _atomic_write_text(self.path / name, text)

    def write_bytes(self, name: str, data: bytes) -> None:
        _atomic_write_bytes(self.path / name, data)

    # ------------------------------------------------------------------ plots
    def plot_curves(self, history, title: str = "") -> None:
        """``J.png`` and ``L.png``: mean over runs and a 95% band (normal approximation)."""
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        epochs = [h.epoch for h in history]
        for name in ("J", "L"):
            vals = torch.stack([getattr(h, name).to(torch.float64) for h in history])  # [epochs, R]
            mean = vals.mean(1)
            half = 1.96 * vals.std(1, unbiased=vals.shape[1] > 1) / max(vals.shape[1], 1) ** 0.5
            fig, ax = plt.subplots(figsize=(5, 3.2))
            ax.plot(epochs, mean, lw=1.5)
            ax.fill_between(epochs, mean - half, mean + half, alpha=0.25)
            ax.set_xlabel("epoch")
            ax.set_ylabel(name)
            ax.set_title(f"{title} {name} (mean, 95% band, {vals.shape[1]} runs)".strip())
            fig.tight_layout()
            buf = io.BytesIO()
            fig.savefig(buf, format="png", dpi=110)
            plt.close(fig)
            _atomic_write_bytes(self.path / f"{name}.png", buf.getvalue())

    # ------------------------------------------------------------------ checkpoints
    def save_checkpoint(self, state: dict) -> None:
        """Everything needed to continue exactly: agent (policies, learners, generators), env, history."""
        buf = io.BytesIO()
        torch.save(state, buf, pickle_module=cloudpickle)
        data = buf.getvalue()
        _atomic_write_bytes(self.path / f"checkpoints/epoch_{state['epoch']:04d}.pt", data)
        _atomic_write_bytes(self.path / CHECKPOINT, data)

    @staticmethod
    def load_checkpoint(run_dir, epoch: int | None = None) -> dict:
        """The last checkpoint of ``run_dir`` or, with ``epoch``, that epoch's (``checkpoints/epoch_NNNN.pt``)."""
        if epoch is not None:
            path = Path(run_dir) / "checkpoints" / f"epoch_{epoch:04d}.pt"
            if not path.is_file():
                have = sorted(p.stem for p in path.parent.glob("epoch_*.pt"))
                raise FileNotFoundError(f"no checkpoint for epoch {epoch} in {run_dir} "
                                        f"(it has: {', '.join(have) or 'none'})")
            return torch.load(path, weights_only=False)
        path = Path(run_dir) / CHECKPOINT
        if not path.is_file():
            raise CheckpointError(f"resume={run_dir}: no checkpoint at {path}; give the run directory of an "
                                  f"earlier train.py run (it holds checkpoints/last.pt)")
        try:
            return torch.load(path, weights_only=False)
        except Exception as err:  # noqa: BLE001 - a truncated or foreign file
            raise CheckpointError(f"resume={run_dir}: {path} is not a readable checkpoint ({err}); resume from an "
                                  f"earlier epoch's file in {path.parent}") from err

    # ------------------------------------------------------------------ transitions for irl/
    def save_transitions(self, batches, name: str = "transitions") -> Path | None:
        """The last evaluation epoch's steps as a TensorDict replay buffer (``rb.dumps``), one entry per
        environment step with ``run``/``env`` indices and the time kept in ``t``."""
        if not batches:
            return None
        from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer

        data = torch.cat(batches, dim=-1)  # [R, E, T]
        R, E, T = data.batch_size
        data.set("run", torch.arange(R).view(R, 1, 1, 1).expand(R, E, T, 1))
        data.set("env", torch.arange(E).view(1, E, 1, 1).expand(R, E, T, 1))
        flat = data.reshape(-1)
        rb = TensorDictReplayBuffer(storage=LazyTensorStorage(flat.numel()))
        rb.extend(flat)
        out = self.path / name
        tmp = self.path / f".{name}.tmp"
        import shutil

        shutil.rmtree(tmp, ignore_errors=True)
        rb.dumps(tmp)
        shutil.rmtree(out, ignore_errors=True)
        os.replace(tmp, out)
        return out


def load_transitions(path):
    """Load a ``transitions/`` folder written by :meth:`RunDir.save_transitions` into a
    ``TensorDictReplayBuffer`` sized to hold it; a missing, truncated or foreign folder raises a
    ``ValueError`` saying which file is wrong."""
    from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer

    path = Path(path)
    meta = path / "storage" / "storage_metadata.json"
    if not (path / "buffer_metadata.json").is_file() or not meta.is_file():
        raise ValueError(f"{path} is not a saved replay buffer (missing buffer_metadata.json or "
                         f"storage/storage_metadata.json); point at the transitions/ folder of a run directory")
    try:
        n = int(json.loads(meta.read_text())["len"])
    except (ValueError, KeyError) as err:
        raise ValueError(f"{meta} is unreadable ({err}): the folder is truncated or was not written by train.py") from err
    rb = TensorDictReplayBuffer(storage=LazyTensorStorage(max(n, 1)))
    try:
        rb.loads(path)
    except Exception as err:  # noqa: BLE001
        raise ValueError(f"{path}: could not load the replay buffer ({type(err).__name__}: {err}); the folder is "
                         f"truncated or foreign") from err
    return rb
