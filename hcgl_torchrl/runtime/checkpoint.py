"""The checkpoint format of a run directory (``checkpoints/epoch_NNNN.pt``, ``checkpoints/last.pt``).

A checkpoint holds data only, never pickled objects: the run's resolved config and its hash, the
epoch, the history of epoch results, counters, the last evaluation's batches where ``transitions/``
still needs them, and the state of the env and the agent as :func:`~.state.state_of` gives it
(tensors, generator states, numbers).  Resume rebuilds env and agent from the run's
``config.yaml`` and loads that state into them; a checkpoint whose config differs from the run's,
or whose state does not fit the rebuilt objects, is refused with what differs.

The file is a ``torch.save`` of ``{"format", "version", "sha256", "payload"}``: the payload is the
``torch.save`` bytes of the content and ``sha256`` their digest, so a file corrupted with its size
unchanged is caught (PyTorch's loader does not check the zip's CRCs).  Both levels load with
``weights_only=True``.
"""
from __future__ import annotations

import hashlib
import io
import json
import pickle
from pathlib import Path

import torch

__all__ = ["FORMAT", "VERSION", "RUNTIME_KEYS", "CheckpointError", "encode", "decode", "read", "config_hash",
           "config_diff", "intact_epochs"]

FORMAT = "hcgl_torchrl.checkpoint"
VERSION = 2
#: Config keys that say how a run is executed, not what it computes: they may differ between the
#: segments of a resumed run and are left out of the config hash (``device``: a run resumes onto
#: the device its command line names, docs/device.md).
RUNTIME_KEYS = ("resume", "resume_epoch", "threads", "progress", "device")


class CheckpointError(RuntimeError):
    """A checkpoint that cannot be used: missing, corrupted, foreign, or of another experiment."""


def _identity(config: dict) -> dict:
    return {k: v for k, v in config.items() if k not in RUNTIME_KEYS}


def config_hash(config: dict) -> str:
    """sha256 of the resolved config (a plain dict) without :data:`RUNTIME_KEYS`."""
    text = json.dumps(_identity(config), sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()


def config_diff(a: dict, b: dict, prefix: str = "") -> list[str]:
    """``key: a vs b`` for every leaf where the configs differ (runtime keys ignored at the top)."""
    a, b = (_identity(a), _identity(b)) if not prefix else (a, b)
    out = []
    for k in sorted(set(a) | set(b), key=str):
        key = f"{prefix}{k}"
        va, vb = a.get(k, "<absent>"), b.get(k, "<absent>")
        if isinstance(va, dict) and isinstance(vb, dict):
            out += config_diff(va, vb, key + ".")
        elif va != vb:
            out.append(f"{key}: {va!r} vs {vb!r}")
    return out


def encode(content: dict) -> bytes:
    """The file bytes of a checkpoint holding ``content`` (plain data: tensors, containers, numbers)."""
    buf = io.BytesIO()
    torch.save(content, buf)
    payload = buf.getvalue()
    outer = io.BytesIO()
    torch.save({"format": FORMAT, "version": VERSION, "sha256": hashlib.sha256(payload).hexdigest(),
                "payload": torch.frombuffer(bytearray(payload), dtype=torch.uint8)}, outer)
    return outer.getvalue()


def decode(path: Path, map_location="cpu") -> dict:
    """The content of the checkpoint file ``path``, checked, its tensors on ``map_location`` (the
    resumed run's device: a checkpoint written on one device loads onto another);
    :class:`CheckpointError` says what is wrong (the caller adds which file to use instead)."""
    try:
        outer = torch.load(path, weights_only=True, map_location="cpu")
    except pickle.UnpicklingError as err:
        raise CheckpointError(f"{path} holds pickled Python objects ({str(err).splitlines()[0][:120]}): a "
                              f"checkpoint of an earlier hcgl_torchrl version or another program's file; this "
                              f"version reads only its own format ({FORMAT} version {VERSION})") from None
    except Exception as err:  # noqa: BLE001 - truncated or garbled bytes
        raise CheckpointError(f"{path} is corrupted ({type(err).__name__}: {str(err).splitlines()[0][:120]})") \
            from None
    if not isinstance(outer, dict) or outer.get("format") != FORMAT:
        what = f"a dict with keys {sorted(map(str, outer))[:6]}" if isinstance(outer, dict) else type(outer).__name__
        raise CheckpointError(f"{path} is not an hcgl_torchrl checkpoint (it holds {what})")
    if outer.get("version") != VERSION:
        raise CheckpointError(f"{path} is an hcgl_torchrl checkpoint of format version {outer.get('version')}; "
                              f"this version reads version {VERSION}")
    payload = outer["payload"].numpy().tobytes()
    if hashlib.sha256(payload).hexdigest() != outer.get("sha256"):
        raise CheckpointError(f"{path} is corrupted (its content does not match its sha256 checksum)")
    try:
        return torch.load(io.BytesIO(payload), weights_only=True, map_location=map_location)
    except pickle.UnpicklingError as err:
        raise CheckpointError(f"{path} holds Python objects, which this version's checkpoints never hold "
                              f"({str(err).splitlines()[-3][:160] if len(str(err).splitlines()) > 2 else err}); it was "
                              f"not written by this version") from None
    except Exception as err:  # noqa: BLE001
        raise CheckpointError(f"{path} is corrupted ({type(err).__name__}: {str(err).splitlines()[0][:120]})") \
            from None


def intact_epochs(folder: Path, below: int | None = None) -> list[int]:
    """Epochs whose ``epoch_NNNN.pt`` in ``folder`` decodes and passes its checksum, newest first
    (only those below ``below`` when given)."""
    out = []
    for p in sorted(Path(folder).glob("epoch_*.pt"), reverse=True):
        try:
            e = int(p.stem.split("_")[1])
        except (IndexError, ValueError):
            continue
        if below is not None and e >= below:
            continue
        try:
            decode(p)
        except CheckpointError:
            continue
        out.append(e)
    return out


def read(run_dir, epoch: int | None = None, map_location="cpu") -> dict:
    """The checked content of ``run_dir``'s checkpoint of ``epoch`` (``None``: ``last.pt``), its
    tensors on ``map_location``; a corrupted file's error names the newest intact earlier epoch and
    the ``resume_epoch=`` to use."""
    folder = Path(run_dir) / "checkpoints"
    path = folder / ("last.pt" if epoch is None else f"epoch_{epoch:04d}.pt")
    if not path.is_file():
        have = sorted(p.name for p in folder.glob("epoch_*.pt")) if folder.is_dir() else []
        raise CheckpointError(f"no checkpoint at {path}" + (f" (the run has {', '.join(have)})" if have else
                              "; give the run directory of an earlier train.py run (it holds checkpoints/last.pt)"))
    try:
        return decode(path, map_location)
    except CheckpointError as err:
        if "corrupted" not in str(err):
            raise
        ok = intact_epochs(folder, epoch)
        hint = (f"; the newest intact checkpoint is {folder / f'epoch_{ok[0]:04d}.pt'}: continue from it with "
                f"resume={run_dir} resume_epoch={ok[0]}" if ok else "; no intact epoch_NNNN.pt is left: start a "
                "fresh run")
        raise CheckpointError(f"{err}{hint}") from None
