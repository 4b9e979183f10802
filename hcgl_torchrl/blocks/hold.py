"""Hold block (thesis §4.1): latches its input when an alarm is received, outputs it until the next."""
from __future__ import annotations

import torch

from .. import keys as K
from .._compat import td_get, td_set
from .base import Block, Carried

__all__ = ["HoldBlock"]


class HoldBlock(Block):
    """``out = where(alarm | reset, input, held)``; at least one alarm edge is expected (without one
    it latches only at the environment's first state)."""

    kind = "hold"
    accepts_alarms = True

    def carried(self):
        return {"out": Carried((self.out_dim,))}

    def dry_run_out_dim(self, in_dims, dtype):
        return int(sum(in_dims))

    def forward(self, td):
        held = td_get(td, K.out_key(self.name))
        if self._terminal(td):
            out = held
        else:
            latch = self._reset_mask(td)
            alarm = self._alarm_in(td)
            if alarm is not None:
                latch = latch | alarm
            out = torch.where(latch, self._inputs(td), held)
        out = self._set_carried(td, "out", out, old=held)
        td_set(td, K.out_key(self.name), out)
        return td
