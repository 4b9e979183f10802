"""The ``transitions/`` folder format: flat environment steps in TorchRL's replay-buffer dump layout
(``TensorDictReplayBuffer.dumps`` of a ``LazyTensorStorage``) plus a checksum sidecar
``checksums.json`` (size and sha256 of every file in the folder).  ``train.py`` writes it
(``trainer.save_transitions``), ``irl/`` reads it (:meth:`irl.data.Demonstrations.from_buffer`).

* Writing (:func:`save_transitions`, :func:`write_transitions`): the folder is dumped under a
  temporary name (``.<name>.tmp`` beside it), the sidecar is written last, then the folder is renamed
  into place, so a reader never sees a half-written folder; :func:`remove_stray` deletes what a killed
  writer left.
* Checking (:func:`check_buffer_folder`) *before* anything reads the folder: every ``.memmap`` file
  the tensordict metadata declares must exist with the size its shape and dtype give, then every file
  must match the sidecar.  TorchRL's loader would zero-fill a truncated file and extend it on disk,
  silently giving wrong data; checking only opens files for reading.
* Loading (:func:`load_transitions`): check, then ``rb.loads`` into a buffer sized to hold the folder;
  :func:`read_transitions`: check, then the stored rows of every memmap leaf as plain tensors, with
  torch alone (what a command-line reader such as ``python -m irl.cli`` needs, without paying for the
  import of tensordict and TorchRL).

The module depends on torch, tensordict and TorchRL only (not on the trainer); tensordict and TorchRL
are imported by the functions that use them.
"""
from __future__ import annotations

import hashlib
import json
import os
import re
import shutil
import time
import warnings
from pathlib import Path
from typing import TYPE_CHECKING

import torch

from .files import atomic_write_text

if TYPE_CHECKING:                 # annotations only: the writers import tensordict themselves
    from tensordict import TensorDictBase

__all__ = ["BufferIntegrityError", "UncheckedBufferWarning", "CHECKSUMS", "CHECKSUM_FORMAT", "CHECKSUM_ALGORITHM",
           "SLEEP_BEFORE_RENAME", "flatten_steps", "write_transitions", "save_transitions", "stray_folder",
           "remove_stray", "buffer_checksums", "check_buffer_folder", "load_transitions", "read_transitions"]

CHECKSUMS = "checksums.json"
CHECKSUM_FORMAT = "hcgl-buffer-checksums/1"
CHECKSUM_ALGORITHM = "sha256"
#: Test-only: seconds :func:`write_transitions` sleeps before renaming the finished temporary folder
#: into place, so that a test can kill the process at that moment (never set it otherwise).
SLEEP_BEFORE_RENAME = "HCGL_TEST_SLEEP_BEFORE_TRANSITIONS_RENAME"


class BufferIntegrityError(ValueError):
    """A saved replay-buffer folder that does not match its metadata or its checksum sidecar."""


class UncheckedBufferWarning(UserWarning):
    """A buffer folder without a checksum sidecar (an older folder or a user's own ``rb.dumps``): its
    sizes, dtypes and shapes were checked, its content was not."""


# ---------------------------------------------------------------------- writing
def flatten_steps(batches) -> TensorDictBase:
    """Steps ``[R, E, T_k]`` (a list of TensorDicts, concatenated along time) as flat transitions
    ``[R * E * T]``, one row per environment step in (run, env, time) order, with the ``run`` and
    ``env`` indices added as ``[1]`` int64 entries (the time index is whatever the steps hold, ``t``
    in ``train.py``'s)."""
    from tensordict import TensorDictBase

    batches = list(batches)
    bad = [i for i, b in enumerate(batches) if not isinstance(b, TensorDictBase) or b.batch_dims != 3]
    if not batches or bad:
        raise ValueError(f"flatten_steps: expected a non-empty list of TensorDicts with batch size [R, E, T], got "
                         f"{[getattr(b, 'batch_size', type(b).__name__) for b in batches]}; pass the epoch's "
                         f"rollout batches (flat transitions go to write_transitions)")
    data = torch.cat(batches, dim=-1)  # [R, E, T]
    R, E, T = data.batch_size
    data.set("run", torch.arange(R).view(R, 1, 1, 1).expand(R, E, T, 1))
    data.set("env", torch.arange(E).view(1, E, 1, 1).expand(R, E, T, 1))
    return data.reshape(-1)


def stray_folder(folder) -> Path:
    """The temporary folder ``.<name>.tmp`` beside ``folder`` that :func:`write_transitions` renames."""
    folder = Path(folder)
    return folder.parent / f".{folder.name}.tmp"


def write_transitions(folder, flat: TensorDictBase) -> Path:
    """Write flat transitions ``[M]`` to ``folder`` in the format of the module docstring: dumped under
    :func:`stray_folder`, the sidecar :func:`buffer_checksums` written last, then renamed into place
    (replacing an earlier ``folder``); returns ``folder``."""
    from tensordict import TensorDictBase
    from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer

    if not isinstance(flat, TensorDictBase) or flat.batch_dims != 1 or flat.numel() == 0:
        raise ValueError(f"write_transitions: expected flat transitions, a TensorDict with batch size [M >= 1], got "
                         f"{getattr(flat, 'batch_size', type(flat).__name__)}; reshape(-1) it first")
    out, tmp = Path(folder), stray_folder(folder)
    rb = TensorDictReplayBuffer(storage=LazyTensorStorage(flat.numel()))
    rb.extend(flat)
    shutil.rmtree(tmp, ignore_errors=True)
    out.parent.mkdir(parents=True, exist_ok=True)
    rb.dumps(tmp)
    atomic_write_text(tmp / CHECKSUMS, json.dumps(buffer_checksums(tmp), indent=1) + "\n")
    if os.environ.get(SLEEP_BEFORE_RENAME):   # test-only hook: a kill lands here
        time.sleep(float(os.environ[SLEEP_BEFORE_RENAME]))
    shutil.rmtree(out, ignore_errors=True)
    os.replace(tmp, out)
    return out


def save_transitions(folder, batches) -> Path | None:
    """Steps ``[R, E, T_k]`` (:func:`flatten_steps`) written to ``folder`` (:func:`write_transitions`);
    ``None`` and nothing written when ``batches`` is empty."""
    if not batches:
        return None
    return write_transitions(folder, flatten_steps(batches))


def remove_stray(folder) -> bool:
    """Delete the temporary folder a :func:`write_transitions` killed before its rename left beside
    ``folder``; returns whether there was one."""
    tmp = stray_folder(folder)
    if not tmp.exists():
        return False
    shutil.rmtree(tmp)
    return True


# ---------------------------------------------------------------------- checking and loading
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
    bytes; with a ``checksums.json`` sidecar (written by :func:`write_transitions`), every file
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
    """Load a ``transitions/`` folder written by :func:`write_transitions` into a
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


def read_transitions(path, checksum: bool = True) -> dict:
    """The stored rows of a ``transitions/`` folder as ``{key: tensor [len, ...]}``, after
    :func:`check_buffer_folder`: top-level keys as strings, nested ones as tuples (``("next", "done")``),
    as ``TensorDict.keys(include_nested=True)`` names them; the same rows and values as
    ``load_transitions(path)[:]``.  Each declared memmap file is read with ``torch.from_file`` (torch
    alone: neither tensordict nor TorchRL is imported).  Leaves the metadata does not declare as plain
    memmaps (non-tensor data, nested tensors, keys stored under encoded file names) are left out; read
    those with :func:`load_transitions`."""
    path = Path(path)
    n = check_buffer_folder(path, checksum)["len"]
    storage = path / "storage"
    out = {}
    for f, (shape, dtype, key) in _declared_memmaps(storage, "").items():
        parts = f.parent.relative_to(storage).parts
        size = torch.Size(shape).numel()
        data = (torch.from_file(str(f), shared=False, size=size, dtype=dtype) if size else
                torch.empty(size, dtype=dtype))
        out[(*parts, key) if parts else key] = data.reshape(shape)[:n]
    return out
