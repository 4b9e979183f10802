"""Function, constant and delay blocks (thesis §4.1.3 "Function Block").

A function block may also raise an *event alarm* (thesis §4.1: "every block can generate alarm
signals"; "wake one of the RL agents ... only when a particular state of the environment is
reached"): ``FunctionBlock(fn, alarm=predicate)`` evaluates ``predicate`` on the block's inputs every
cycle and raises its alarm where it holds, with the same timing as a control block's alarm (raised
into ``("next", ...)`` in cycle t, seen by consumers in cycle t + 1).
"""
from __future__ import annotations

from typing import Callable

import torch

from .. import keys as K
from .._compat import td_get, td_set
from .base import Block, Carried

__all__ = ["FunctionBlock", "ConstantBlock", "DelayBlock"]


class FunctionBlock(Block):
    """Any stateless function of the block's state vector: features, errors, intrinsic rewards.

    Args:
        fn: a callable or ``nn.Module``.  By default it receives the concatenation of the data
            inputs (the thesis's block state); with ``split_inputs=True`` it receives one tensor per
            data edge, in edge order (``fn(state, setpoint)`` reads better for error blocks).
        out_dim: size of the output; inferred by a dry run on zeros when omitted.
        in_dim: expected size of the concatenated input; an ``nn.Linear`` or a module with an
            integer ``in_dim`` attribute (the feature modules) declares it itself.
        alarm: optional event predicate, called like ``fn`` (same inputs, same ``split_inputs``),
            returning a boolean (or 0/1) tensor ``[..., 1]``: the block raises its alarm where it
            holds, so ``g.alarm(<this block>, <consumer>)`` wakes the consumer one cycle later.

    Inside a selector chain the block holds its last output and raises no alarm where the chain is
    not active.  In the terminal cycle of a done step (no decisions) it raises no alarm.
    """

    kind = "function"

    def __init__(self, fn: Callable, out_dim: int | None = None, in_dim: int | None = None,
                 split_inputs: bool = False, alarm: Callable | None = None):
        if in_dim is None and isinstance(fn, torch.nn.Linear):
            in_dim = fn.in_features
        if in_dim is None and isinstance(getattr(fn, "in_dim", None), int):
            in_dim = fn.in_dim  # feature modules declare their input size
        super().__init__(in_dim=in_dim, out_dim=out_dim)
        if not callable(fn):
            raise TypeError(f"FunctionBlock: fn must be callable, got {type(fn).__name__}")
        if alarm is not None and not callable(alarm):
            raise TypeError(f"FunctionBlock: alarm must be a callable predicate on the block's inputs, got "
                            f"{type(alarm).__name__}")
        self.fn = fn
        self.split_inputs = split_inputs
        self.alarm = alarm

    @property
    def raises_alarm(self) -> bool:
        return self.alarm is not None

    def carried(self):
        return {"out": Carried((self.out_dim,))} if self.active_key is not None else {}

    def _call(self, fn, td):
        if self.split_inputs:
            return fn(*[td_get(td, k) for k in self.input_keys])
        return fn(self._inputs(td))

    def forward(self, td):
        out = self._call(self.fn, td)
        if self.active_key is not None:
            out = self._set_carried(td, "out", out)
        td.set(K.out_key(self.name), out)
        if self.alarm is not None:
            td_set(td, K.nxt(K.alarm_key(self.name)), self._event(td))
        return td

    def _event(self, td):
        shape = (*td.batch_size, 1)
        if self._terminal(td):
            return torch.zeros(shape, dtype=torch.bool, device=td.device)
        a = self._call(self.alarm, td)
        a = torch.as_tensor(a, device=td.device)
        try:
            a = a.to(torch.bool).expand(shape)
        except RuntimeError:
            raise ValueError(f"FunctionBlock {self.name!r}: its alarm predicate returned shape {list(a.shape)}, "
                             f"expected {list(shape)} (one flag per environment, trailing size 1: end the "
                             f"predicate with [..., 0:1] or .unsqueeze(-1))") from None
        active = self._active(td)
        return a if active is None else a & active

    def dry_run_out_dim(self, in_dims, dtype):
        xs = [torch.zeros(1, d, dtype=dtype) for d in in_dims]
        with torch.no_grad():
            y = self.fn(*xs) if self.split_inputs else self.fn(torch.cat(xs, -1))
        return int(y.shape[-1])


class DelayBlock(Block):
    """Unit delay ``z^-1``: outputs the value its input had in the previous cycle (zeros in the first
    cycle of an environment episode).

    Its output depends on no input of the current cycle, so an edge out of a delay block does not
    count as a dependency: it is the way to close a data loop between blocks (a filter reading its
    own last output, two blocks reading each other), which :meth:`ControlGraph.compile` otherwise
    refuses as a cycle.  Consumers read the carried value ``("hcgl", name, "state", "prev")`` left
    by the previous cycle; the block itself runs after its input and stores it for the next cycle.
    Not part of the thesis's block set; it is the control engineer's standard way out of an
    algebraic loop.
    """

    kind = "delay"
    delays = True

    def __init__(self, in_dim: int | None = None):
        super().__init__(in_dim=in_dim, out_dim=in_dim)

    def carried(self):
        return {"prev": Carried((self.out_dim,))}

    def dry_run_out_dim(self, in_dims, dtype):
        return int(sum(in_dims))

    @staticmethod
    def output_key(name: str):
        """Where consumers of the delay block ``name`` read the delayed value: the carried root value,
        there before the cycle starts."""
        return K.state_key(name, "prev")

    def forward(self, td):
        prev = td_get(td, self.carried_key("prev"))
        x = self._inputs(td)
        if self._terminal(td):
            x = prev
        self._set_carried(td, "prev", x.to(prev.dtype), old=prev)
        td_set(td, K.out_key(self.name), prev)
        return td


class ConstantBlock(Block):
    """Outputs a constant vector on every cycle, broadcast to the batch."""

    kind = "constant"
    accepts_inputs = False

    def __init__(self, value, dtype: torch.dtype | None = None):
        value = torch.as_tensor(value, dtype=dtype)
        if not value.is_floating_point():
            value = value.to(torch.get_default_dtype())
        if value.ndim == 0:
            value = value.reshape(1)
        if value.ndim != 1:
            raise ValueError(f"ConstantBlock: value must be a scalar or a vector, got shape {list(value.shape)}")
        super().__init__(in_dim=0, out_dim=int(value.shape[0]))
        self.register_buffer("value", value)

    def forward(self, td):
        td_set(td, K.out_key(self.name), self.value.expand(*td.batch_size, self.out_dim))
        return td
