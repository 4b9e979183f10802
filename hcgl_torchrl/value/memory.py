"""Process memory setting for the batched learners: keep freed tensor memory for reuse.

A DQN update at ``R = 25`` on the prey-predator network allocates and frees ~60 MB of
``[25, 500, 300]``-sized tensors (15 MB each: activations, gradients, the optimiser's ``sqrt``
temporary).  With glibc's default heuristics such blocks are returned to the kernel (``munmap`` or
heap trimming) and the next update faults them in again, zero-filled, a cost paid on every update.
:func:`keep_freed_memory` sets ``M_MMAP_THRESHOLD`` to glibc's maximum (32 MiB: smaller blocks come
from the heap) and ``M_TRIM_THRESHOLD`` to 2 GiB (the heap is not trimmed), so that an update reuses
the blocks the previous one freed instead of faulting them in again (with and without:
``python -m bench.value`` and ``HCGL_KEEP_FREED_MEMORY=0``; docs/value.md, "Performance").  The
cost: the process keeps its peak heap.

It is process-wide (every allocation of the process, the plain-PyTorch loop of ``bench.value``
included), idempotent, and a no-op off glibc, with ``HCGL_KEEP_FREED_MEMORY=0``, or with
``HCGL_COMPAT=stock`` (the switch that turns every non-stock path off: :mod:`hcgl_torchrl._compat`).
``mallopt`` is a stable glibc interface, so the installed torch / TorchRL versions do not gate it.
:class:`~hcgl_torchrl.value.DQNLearner` calls it when built.
"""
from __future__ import annotations

import ctypes
import ctypes.util
import os

from .. import _compat as compat

__all__ = ["keep_freed_memory"]

_M_TRIM_THRESHOLD, _M_MMAP_THRESHOLD = -1, -3
_done: bool | None = None


def keep_freed_memory() -> bool:
    """Apply the setting once per process; ``True`` if glibc accepted it."""
    global _done
    if _done is not None:
        return _done
    _done = False
    if os.environ.get("HCGL_KEEP_FREED_MEMORY", "1") == "0" or compat.mode() == "stock":
        return _done
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
        mallopt = libc.mallopt
    except (OSError, AttributeError):
        return _done
    mallopt.argtypes, mallopt.restype = [ctypes.c_int, ctypes.c_int], ctypes.c_int
    _done = bool(mallopt(_M_MMAP_THRESHOLD, 32 << 20)) and bool(mallopt(_M_TRIM_THRESHOLD, (1 << 31) - 1))
    return _done
