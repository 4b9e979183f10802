"""The block: a node of the control graph (thesis §4.1.3), as a ``TensorDictModuleBase``.

A block is created unwired; :meth:`ControlGraph.compile` wires it (its name, the keys of its data
inputs in edge order, its alarm and reward sources, the selector ``active`` / ``enter`` keys when it
sits in a selector chain) and sets ``in_keys`` / ``out_keys``.  Every block then runs once per control
cycle on the whole ``[R, E]`` batch; gating is done with masks (``torch.where``), never with Python
branches on data.

Timing (one rule for every block): the root of cycle ``t`` holds carried values as they were at the
end of cycle ``t - 1``; a block writes its new carried values to ``("next", ...)`` and its output to
the root.  Alarms are raised into ``("next", ...)``, so a consumer sees an alarm one cycle after it
was raised, whatever the evaluation order (the low-level block ends its induced episode at ``s_t`` and
still outputs an action there; the high level decides at ``s_{t+1}``, as in the original code).
"""
from __future__ import annotations

from dataclasses import dataclass

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase

from .. import keys as K
from .._compat import td_get, td_set

__all__ = ["Block", "Carried"]


@dataclass(frozen=True)
class Carried:
    """A carried (recurrent) entry of a block: trailing shape, dtype (``None``: the graph's float
    dtype) and the value written on every (partial) reset."""

    shape: tuple
    dtype: torch.dtype | None = None
    default: float | bool | int = 0


class Block(TensorDictModuleBase):
    """Base class of every block.

    Subclasses set ``kind`` (for diagrams and ``describe()``), may declare ``in_dim`` (the expected
    size of the concatenated input, checked at compile time) and ``out_dim`` (inferred by a dry run
    when ``None``), list their carried state in :meth:`carried`, and implement ``forward``.
    """

    kind = "block"
    raises_alarm = False
    accepts_inputs = True
    accepts_alarms = False  # True: forward reads the alarm inputs (compile refuses alarm edges otherwise)
    delays = False  # True: the output is last cycle's value, so edges out of the block add no dependency

    def __init__(self, in_dim: int | None = None, out_dim: int | None = None):
        super().__init__()
        self.in_dim, self.out_dim = in_dim, out_dim
        self.name: str | None = None
        self.input_keys: list = []
        self.alarm_keys: list = []
        self.reward_key = None
        self.active_key = None  # selector chain: this block runs only where the key is True
        self.enter_key = None   # selector chain: the chain became selected this cycle (acts as a reset)
        self.in_keys, self.out_keys = [], []

    # ------------------------------------------------------------------ wiring (called by compile)
    def carried(self) -> dict[str, Carried]:
        """Carried entries under ``("hcgl", name, "state", <entry>)``; the output is carried when the
        block holds it (``"out"`` maps to ``("hcgl", name, "out")``)."""
        return {}

    def wire(self, name, input_keys, alarm_keys, reward_key, active_key=None, enter_key=None):
        self.name = name
        self.input_keys, self.alarm_keys = list(input_keys), list(alarm_keys)
        self.reward_key, self.active_key, self.enter_key = reward_key, active_key, enter_key
        ins = list(input_keys) + list(alarm_keys) + ([reward_key] if reward_key is not None else [])
        ins += [k for k in (active_key, enter_key) if k is not None] + [K.IS_INIT_KEY]
        ins += [self.carried_key(c) for c in self.carried()]
        self.in_keys = list(dict.fromkeys(ins))
        outs = [K.out_key(name)] + [K.nxt(self.carried_key(c)) for c in self.carried()]
        if self.raises_alarm:
            outs.append(K.nxt(K.alarm_key(name)))
        self.out_keys = list(dict.fromkeys(outs + self.extra_out_keys()))

    def extra_out_keys(self) -> list:
        return []

    def carried_key(self, entry: str):
        return K.out_key(self.name) if entry == "out" else K.state_key(self.name, *entry.split("/"))

    # ------------------------------------------------------------------ helpers for forward
    def _inputs(self, td: TensorDictBase) -> torch.Tensor:
        ks = self.input_keys
        if len(ks) == 1:
            return td_get(td, ks[0])
        return torch.cat([td_get(td, k) for k in ks], dim=-1)

    _terminal_mode = False

    def _terminal(self, td: TensorDictBase) -> bool:
        """True in the terminal cycle evaluated on a done step's next state (no decisions there);
        set by :meth:`CompiledGraph.terminal_cycle` (a Python flag, not data)."""
        return self._terminal_mode

    def _reset_mask(self, td: TensorDictBase) -> torch.Tensor:
        """``is_init`` (first cycle after a (partial) reset), or the chain was entered this cycle."""
        r = td_get(td, K.IS_INIT_KEY)
        if self.enter_key is not None:
            r = r | td_get(td, self.enter_key)
        return r

    def _alarm_in(self, td: TensorDictBase):
        """Any received alarm, ``None`` when the block has no alarm input."""
        if not self.alarm_keys:
            return None
        a = td_get(td, self.alarm_keys[0])
        for k in self.alarm_keys[1:]:
            a = a | td_get(td, k)
        return a

    def _active(self, td: TensorDictBase):
        return None if self.active_key is None else td_get(td, self.active_key)

    def _set_carried(self, td, entry, new, old=None):
        """Write a carried entry to ``next``; inside an inactive chain keep ``old``."""
        active = self._active(td)
        if active is not None:
            old = td_get(td, self.carried_key(entry)) if old is None else old
            new = torch.where(active, new, old)
        td_set(td, K.nxt(self.carried_key(entry)), new)
        return new

    def dry_run_out_dim(self, in_dim: int, dtype: torch.dtype) -> int:
        """Output size from a dry run on zeros (used when ``out_dim`` is not declared)."""
        raise NotImplementedError(f"{type(self).__name__} must declare out_dim")

    def extra_repr(self) -> str:
        return f"name={self.name!r}, in_dim={self.in_dim}, out_dim={self.out_dim}"
