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

``keep_freed_memory(large=True)`` also sets ``M_MMAP_MAX`` to 0: blocks above the 32 MiB threshold
come from the heap as well, so they are reused instead of mapped and faulted in afresh on every
allocation.  The policy-gradient learners call it (:class:`~hcgl_torchrl.learners.PolicyGradient`):
a GPOMDP batch over tile features is a dense ``[R, n, T, P]`` of ~150 MB (the Ghavamzadeh agent's
subtask controllers, ``P = 751``), and faulting those pages in afresh for every batch cost about a
quarter of that experiment's time (``python -m bench.long --which ghavamzadeh``, with and without
``HCGL_KEEP_FREED_MEMORY=0``; docs/speed.md, "Long experiments").
Only where memory is placed changes, never a value: the same seed gives the same bits.
"""
from __future__ import annotations

import ctypes
import ctypes.util
import os

from .. import _compat as compat

__all__ = ["keep_freed_memory"]

_M_TRIM_THRESHOLD, _M_MMAP_THRESHOLD, _M_MMAP_MAX = -1, -3, -4
_done: bool | None = None
_large_done: bool | None = None


def _mallopt():
    """glibc's ``mallopt``, or ``None`` (off glibc, or switched off by the environment)."""
    if os.environ.get("HCGL_KEEP_FREED_MEMORY", "1") == "0" or compat.mode() == "stock":
        return None
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
        mallopt = libc.mallopt
    except (OSError, AttributeError):
        return None
    mallopt.argtypes, mallopt.restype = [ctypes.c_int, ctypes.c_int], ctypes.c_int
    return mallopt


def keep_freed_memory(large: bool = False) -> bool:
    """Apply the setting once per process; ``True`` if glibc accepted it.  ``large``: blocks above
    32 MiB from the heap too (``M_MMAP_MAX = 0``, see the module docstring)."""
    global _done, _large_done
    if _done is None:
        mallopt = _mallopt()
        _done = mallopt is not None and (bool(mallopt(_M_MMAP_THRESHOLD, 32 << 20))
                                         and bool(mallopt(_M_TRIM_THRESHOLD, (1 << 31) - 1)))
    if not large:
        return _done
    if _large_done is None:
        mallopt = _mallopt() if _done else None
        _large_done = mallopt is not None and bool(mallopt(_M_MMAP_MAX, 0))
    return _large_done
