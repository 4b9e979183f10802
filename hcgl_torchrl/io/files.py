"""Atomic file writes: a file is written to a temporary name beside it, flushed to disk and moved
into place (``os.replace``), so that a reader never sees a half-written file and an interrupted
writer never corrupts the copy written before.  ``train.py``'s run directories and ``irl/``'s reports
are written this way."""
from __future__ import annotations

import os
from pathlib import Path

__all__ = ["atomic_write_bytes", "atomic_write_text"]


def atomic_write_bytes(path, data: bytes) -> Path:
    """Write ``data`` to ``path`` (parent folders created) through ``<path>.tmp`` and a rename; returns
    the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "wb") as f:
        f.write(data)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)
    return path


def atomic_write_text(path, text: str) -> Path:
    """:func:`atomic_write_bytes` of ``text`` encoded as UTF-8."""
    return atomic_write_bytes(path, text.encode())
