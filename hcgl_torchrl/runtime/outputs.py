"""Files of a run directory (docs/train.md, "Outputs"): metrics, summary, curves, diagram, checkpoints, transitions.

Every file is written to a temporary name and moved into place (``os.replace``), so an interrupted
run never leaves a half-written file and never corrupts what an earlier epoch wrote.

A saved ``transitions/`` folder carries a checksum sidecar (``checksums.json``: size and sha256 of
every file in it).  :func:`check_buffer_folder` checks a folder against its tensordict metadata
(every declared ``.memmap`` file present with the size its shape and dtype give) and against the
sidecar *before* anything reads it: TorchRL's loader would zero-fill a truncated file and extend it
on disk, silently giving wrong data.  Checking only opens files for reading.
"""
from __future__ import annotations

import csv
import hashlib
import io
import json
import os
import re
import warnings
from pathlib import Path

import torch

from . import checkpoint
from .checkpoint import CheckpointError

__all__ = ["RunDir", "CheckpointError", "BufferIntegrityError", "UncheckedBufferWarning", "buffer_checksums",
           "check_buffer_folder", "load_transitions", "t_band", "t_quantile"]

CHECKPOINT = "checkpoints/last.pt"
CHECKSUMS = "checksums.json"
CHECKSUM_FORMAT = "hcgl-buffer-checksums/1"
CHECKSUM_ALGORITHM = "sha256"
#: Test-only: seconds :meth:`RunDir.save_transitions` sleeps before renaming the finished temporary
#: folder into place, so that a test can kill the process at that moment (never set it otherwise).
SLEEP_BEFORE_RENAME = "HCGL_TEST_SLEEP_BEFORE_TRANSITIONS_RENAME"


class BufferIntegrityError(ValueError):
    """A saved replay-buffer folder that does not match its metadata or its checksum sidecar."""


class UncheckedBufferWarning(UserWarning):
    """A buffer folder without a checksum sidecar (an older folder or a user's own ``rb.dumps``): its
    sizes, dtypes and shapes were checked, its content was not."""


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
            _atomic_write_bytes(self.path / f"{name}.png", buf.getvalue())

    # ------------------------------------------------------------------ checkpoints
    def save_checkpoint(self, content: dict) -> None:
        """``content`` (plain data, :mod:`~.checkpoint`) as ``checkpoints/epoch_NNNN.pt`` and
        ``checkpoints/last.pt``, each written to a temporary name and renamed."""
        data = checkpoint.encode(content)
        _atomic_write_bytes(self.path / f"checkpoints/epoch_{content['epoch']:04d}.pt", data)
        _atomic_write_bytes(self.path / CHECKPOINT, data)

    @staticmethod
    def load_checkpoint(run_dir, epoch: int | None = None) -> dict:
        """The checked content of the last checkpoint of ``run_dir`` or, with ``epoch``, of that
        epoch's (:func:`~.checkpoint.read`); :class:`CheckpointError` when it cannot be used."""
        return checkpoint.read(run_dir, epoch)

    # ------------------------------------------------------------------ transitions for irl/
    def save_transitions(self, batches, name: str = "transitions") -> Path | None:
        """The last evaluation epoch's steps as a TensorDict replay buffer (``rb.dumps``), one entry per
        environment step with ``run``/``env`` indices and the time kept in ``t``, plus the checksum
        sidecar ``checksums.json`` (:func:`buffer_checksums`); the folder is written under a
        temporary name and renamed into place."""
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
        _atomic_write_text(tmp / CHECKSUMS, json.dumps(buffer_checksums(tmp), indent=1) + "\n")
        if os.environ.get(SLEEP_BEFORE_RENAME):   # test-only hook: a kill lands here (tests: runtime/)
            import time

            time.sleep(float(os.environ[SLEEP_BEFORE_RENAME]))
        shutil.rmtree(out, ignore_errors=True)
        os.replace(tmp, out)
        return out

    def remove_stray_transitions(self, name: str = "transitions") -> bool:
        """Delete ``.<name>.tmp``, the folder a :meth:`save_transitions` killed before its rename
        leaves behind; returns whether there was one.  Called when a run is resumed."""
        import shutil

        tmp = self.path / f".{name}.tmp"
        if not tmp.exists():
            return False
        shutil.rmtree(tmp)
        return True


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


def _file_digest(path: Path, algorithm: str) -> str:
    with open(path, "rb") as f:
        return hashlib.file_digest(f, algorithm).hexdigest()


def buffer_checksums(folder) -> dict:
    """The checksum sidecar of a buffer folder: size and :data:`CHECKSUM_ALGORITHM` digest of every
    file in it (the memmaps, the tensordict and buffer metadata), by path relative to ``folder``."""
    folder = Path(folder)
    files = {f.relative_to(folder).as_posix(): {"bytes": f.stat().st_size,
                                               CHECKSUM_ALGORITHM: _file_digest(f, CHECKSUM_ALGORITHM)}
             for f in sorted(folder.rglob("*")) if f.is_file() and f.name != CHECKSUMS}
    return {"format": CHECKSUM_FORMAT, "algorithm": CHECKSUM_ALGORITHM, "files": files}


_SAFE_KEY = re.compile(r"^[\w.-]+$")


def _declared_memmaps(storage: Path, fix: str) -> dict:
    """``{file: (shape, dtype, key)}`` of every ``.memmap`` file the tensordict metadata under
    ``storage`` declares (``meta.json``, one per nested tensordict), after checking its entries."""
    out, todo = {}, [storage]
    while todo:
        folder = todo.pop()
        meta_file = folder / "meta.json"
        try:
            meta = json.loads(meta_file.read_text())
        except (OSError, ValueError) as err:
            raise BufferIntegrityError(f"{meta_file}: unreadable tensordict metadata ({type(err).__name__}: {err}); "
                                       f"{fix}") from None
        rows = (meta.get("shape") or [None])[0]
        for key, entry in meta.items():
            if not isinstance(entry, dict):
                continue
            if entry.get("type") == "TensorDict" and (folder / key / "meta.json").is_file():
                todo.append(folder / key)
            if "dtype" not in entry or "shape" not in entry or entry.get("is_nested") or not _SAFE_KEY.match(key):
                continue   # no plain memmap leaf (sub-tensordict, non-tensor data, nested tensor, a key
                #            tensordict stores under an encoded file name): the sidecar still covers it
            dtype = getattr(torch, str(entry["dtype"]).replace("torch.", ""), None)
            shape = entry["shape"]
            if not isinstance(dtype, torch.dtype) or not all(isinstance(d, int) and d >= 0 for d in shape):
                raise BufferIntegrityError(f"{meta_file}: key {key!r} has dtype {entry['dtype']!r} and shape {shape}, "
                                           f"not a torch dtype and a list of sizes; {fix}")
            if rows is not None and (not shape or shape[0] != rows):
                raise BufferIntegrityError(f"{meta_file}: key {key!r} has shape {shape}, expected {rows} rows (the "
                                           f"tensordict's batch size {meta.get('shape')}); {fix}")
            out[folder / f"{key}.memmap"] = (shape, dtype, key)
    return out


def check_buffer_folder(path, checksum: bool = True) -> dict:
    """Check a saved replay-buffer folder before anything reads it; returns ``{"len": stored
    transitions, "capacity": rows of the saved storage, "checksum": whether digests were verified}``.

    Checks, in order: the folder has ``buffer_metadata.json`` and ``storage/storage_metadata.json``;
    every ``.memmap`` file the tensordict metadata declares exists with ``prod(shape) * itemsize``
    bytes; with a ``checksums.json`` sidecar (written by :meth:`RunDir.save_transitions`), every file
    it lists has the recorded size and digest (reading every byte once, which is what takes time on a
    large buffer; ``checksum=False`` skips it).  A folder without the sidecar passes after the first two checks
    with an :class:`UncheckedBufferWarning`.  Raises :class:`BufferIntegrityError` (a
    ``ValueError``) naming the file, what was expected and what was found.  Files are only opened
    for reading."""
    path = Path(path)
    fix = ("the folder was truncated or altered after it was saved: restore it from a copy, or write it again "
           "(train.py with trainer.save_transitions=true)")
    meta = path / "storage" / "storage_metadata.json"
    if not (path / "buffer_metadata.json").is_file() or not meta.is_file():
        raise BufferIntegrityError(f"{path} is not a saved replay buffer (missing buffer_metadata.json or "
                                   f"storage/storage_metadata.json); point at the transitions/ folder of a run "
                                   f"directory")
    try:
        n = int(json.loads(meta.read_text())["len"])
    except (ValueError, KeyError, TypeError) as err:
        raise BufferIntegrityError(f"{meta} is unreadable ({type(err).__name__}: {err}); {fix}") from None
    declared = _declared_memmaps(path / "storage", fix)
    capacity = max((shape[0] for shape, _, _ in declared.values() if shape), default=n)
    for f, (shape, dtype, key) in declared.items():
        expected = torch.Size(shape).numel() * torch.empty((), dtype=dtype).element_size()
        if not f.is_file():
            if expected:
                raise BufferIntegrityError(f"{f}: missing (key {key!r}, shape {shape}, {dtype}: {expected} bytes "
                                           f"expected); {fix}")
            continue
        found = f.stat().st_size
        if found != expected:
            raise BufferIntegrityError(f"{f}: {found} bytes, expected {expected} (key {key!r}, shape {shape}, "
                                       f"{dtype}); {fix}")
        if shape and n > shape[0]:
            raise BufferIntegrityError(f"{meta}: len {n} but {f.name} holds {shape[0]} rows; {fix}")
    if not checksum:
        return {"len": n, "capacity": capacity, "checksum": False}
    sidecar = path / CHECKSUMS
    if not sidecar.is_file():
        warnings.warn(f"{path}: no {CHECKSUMS} (an older folder or a plain rb.dumps): sizes, dtypes and shapes "
                      f"checked, content not verified by checksum", UncheckedBufferWarning, stacklevel=2)
        return {"len": n, "capacity": capacity, "checksum": False}
    try:
        record = json.loads(sidecar.read_text())
        algorithm, files = record["algorithm"], record["files"]
        if record.get("format") != CHECKSUM_FORMAT or algorithm not in hashlib.algorithms_guaranteed:
            raise ValueError(f"format {record.get('format')!r} / algorithm {algorithm!r}, expected "
                             f"{CHECKSUM_FORMAT!r} / a hashlib algorithm")
        bad = [rel for rel, w in files.items() if not (isinstance(w, dict) and {"bytes", algorithm} <= set(w))]
        if bad:
            raise ValueError(f"entries {bad[:3]} lack 'bytes' or {algorithm!r}")
    except (ValueError, KeyError, TypeError) as err:
        raise BufferIntegrityError(f"{sidecar}: unreadable checksum sidecar ({type(err).__name__}: {err}); {fix} "
                                   f"(or delete {CHECKSUMS} to load without a content check)") from None
    for rel, want in files.items():
        f = path / rel
        if not f.is_file():
            raise BufferIntegrityError(f"{f}: missing ({want['bytes']} bytes recorded in {CHECKSUMS}); {fix}")
        found = f.stat().st_size
        if found != want["bytes"]:
            raise BufferIntegrityError(f"{f}: {found} bytes, expected {want['bytes']} (recorded in {CHECKSUMS}); "
                                       f"{fix}")
        digest = _file_digest(f, algorithm)
        if digest != want[algorithm]:
            raise BufferIntegrityError(f"{f}: {algorithm} {digest[:16]}..., expected {want[algorithm][:16]}... "
                                       f"(recorded in {CHECKSUMS}; same size, corrupted content); {fix}")
    return {"len": n, "capacity": capacity, "checksum": True}


def load_transitions(path, checksum: bool = True):
    """Load a ``transitions/`` folder written by :meth:`RunDir.save_transitions` into a
    ``TensorDictReplayBuffer`` sized to hold it, after :func:`check_buffer_folder`: a missing,
    truncated, corrupted or foreign folder raises a :class:`BufferIntegrityError` (a ``ValueError``)
    saying which file is wrong, and the folder is left as it was.  ``checksum=False`` skips the
    content digests (sizes, dtypes and shapes are still checked)."""
    from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer

    path = Path(path)
    rb = TensorDictReplayBuffer(storage=LazyTensorStorage(max(check_buffer_folder(path, checksum)["capacity"], 1)))
    try:
        rb.loads(path)
    except Exception as err:  # noqa: BLE001
        raise BufferIntegrityError(f"{path}: could not load the replay buffer ({type(err).__name__}: {err}); the "
                                   f"folder is foreign or was altered after it was saved") from err
    return rb
