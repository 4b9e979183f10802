"""Ship demonstrations: generation from the experts' distribution, the replay-buffer folder that
:meth:`irl.data.Demonstrations.from_buffer` reads, and a per-call peak-memory meter.

The folder holds flat transitions (one row per valid step) with ``run`` (0), ``env`` (the trajectory),
``t``, ``observation``, ``action`` (as applied, clipped to ``[-pi/12, pi/12]``), ``("next",
"observation")``, ``("next", "done")`` (True at each trajectory's last step), ``("next",
"terminated")`` (True where it ended at the gate or out of the field) and ``theta`` (the expert's
parameters), in the TorchRL ``TensorDictReplayBuffer.dumps`` layout of ``train.py``'s
``transitions/``.
"""
from __future__ import annotations

import ctypes
from pathlib import Path

import torch
from tensordict import TensorDict

from ..data import Demonstrations
from .ship_rl import evaluate

__all__ = ["expert_demonstrations", "save_demonstrations", "PeakRSS", "fix_malloc_threshold"]


def expert_demonstrations(theta: torch.Tensor, pfeat, horizon: int, gamma: float, rfeat=None):
    """Deterministic rollouts of the experts ``theta [B, P]`` (:func:`.ship_rl.evaluate`):
    ``(demos [B, T], terminated [B], Phi [B, K])`` (``Phi``: the discounted ``rfeat`` returns; None
    without ``rfeat``)."""
    out = evaluate(theta, pfeat, horizon, gamma, rfeat)
    return out["demos"], out["terminated"], out.get("Phi")


def save_demonstrations(folder, demos: Demonstrations, terminated: torch.Tensor) -> Path:
    """Write ``demos`` (``[N, T]``) as a ``transitions/`` folder (module docstring) with
    :func:`hcgl_torchrl.io.transitions.write_transitions`: checksummed, atomic."""
    from hcgl_torchrl.io.transitions import write_transitions

    m = demos.mask
    N, T = m.shape
    last = torch.zeros_like(m)
    last[torch.arange(N), demos.lengths - 1] = True
    env_id = torch.arange(N).unsqueeze(1).expand(N, T)[m]
    t = torch.arange(T).unsqueeze(0).expand(N, T)[m]
    data = {"run": torch.zeros_like(env_id).unsqueeze(-1), "env": env_id.unsqueeze(-1), "t": t.unsqueeze(-1),
            "observation": demos.observation[m], "action": demos.action[m],
            "next": {"observation": demos.next_observation[m], "done": last[m].unsqueeze(-1),
                     "terminated": (last & terminated.reshape(N, 1))[m].unsqueeze(-1)}}
    if demos.params is not None:
        data["theta"] = demos.params.unsqueeze(1).expand(N, T, -1)[m]
    return write_transitions(folder, TensorDict(data, batch_size=[int(m.sum())]))


def fix_malloc_threshold(nbytes: int = 1 << 17) -> bool:
    """glibc: serve every allocation of ``nbytes`` or more by ``mmap`` and give it back on free
    (``mallopt(M_MMAP_THRESHOLD)``, which also stops the threshold from adapting), so that the resident
    set follows the live tensors and :class:`PeakRSS` sees each method's own peak.  False if unavailable."""
    try:
        return bool(ctypes.CDLL("libc.so.6").mallopt(-3, int(nbytes)))
    except (OSError, AttributeError):
        return False


def _status(key: str) -> int | None:
    try:
        with open("/proc/self/status") as fh:
            for line in fh:
                if line.startswith(key):
                    return int(line.split()[1]) * 1024
    except OSError:
        return None
    return None


class PeakRSS:
    """``with PeakRSS() as m: ...`` then ``m.peak_bytes``: the peak resident set size during the block
    above the resident size at its start (Linux: the high-water mark ``VmHWM`` is reset by writing 5 to
    ``/proc/self/clear_refs``).  ``peak_bytes`` is None where that is not available."""

    def __enter__(self):
        self.peak_bytes = None
        try:
            with open("/proc/self/clear_refs", "w") as fh:
                fh.write("5")
            self.base = _status("VmRSS:")
        except OSError:
            self.base = None
        return self

    def __exit__(self, *exc):
        hwm = _status("VmHWM:")
        if self.base is not None and hwm is not None:
            self.peak_bytes = max(0, hwm - self.base)
        return False
