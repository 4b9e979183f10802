"""Function and constant blocks (thesis §4.1.3 "Function Block")."""
from __future__ import annotations

from typing import Callable

import torch

from .. import keys as K
from .base import Block, Carried

__all__ = ["FunctionBlock", "ConstantBlock"]


class FunctionBlock(Block):
    """Any stateless function of the block's state vector: features, errors, intrinsic rewards.

    Args:
        fn: a callable or ``nn.Module``.  By default it receives the concatenation of the data
            inputs (the thesis's block state); with ``split_inputs=True`` it receives one tensor per
            data edge, in edge order (``fn(state, setpoint)`` reads better for error blocks).
        out_dim: size of the output; inferred by a dry run on zeros when omitted.
        in_dim: expected size of the concatenated input; an ``nn.Linear`` or a module with an
            integer ``in_dim`` attribute (the feature modules) declares it itself.

    Inside a selector chain the block holds its last output where the chain is not active.
    """

    kind = "function"

    def __init__(self, fn: Callable, out_dim: int | None = None, in_dim: int | None = None,
                 split_inputs: bool = False):
        if in_dim is None and isinstance(fn, torch.nn.Linear):
            in_dim = fn.in_features
        if in_dim is None and isinstance(getattr(fn, "in_dim", None), int):
            in_dim = fn.in_dim  # feature modules declare their input size
        super().__init__(in_dim=in_dim, out_dim=out_dim)
        if not callable(fn):
            raise TypeError(f"FunctionBlock: fn must be callable, got {type(fn).__name__}")
        self.fn = fn
        self.split_inputs = split_inputs

    def carried(self):
        return {"out": Carried((self.out_dim,))} if self.active_key is not None else {}

    def _call_fn(self, td):
        if self.split_inputs:
            return self.fn(*[td.get(k) for k in self.input_keys])
        return self.fn(self._inputs(td))

    def forward(self, td):
        out = self._call_fn(td)
        if self.active_key is not None:
            out = self._set_carried(td, "out", out)
        td.set(K.out_key(self.name), out)
        return td

    def dry_run_out_dim(self, in_dims, dtype):
        xs = [torch.zeros(1, d, dtype=dtype) for d in in_dims]
        with torch.no_grad():
            y = self.fn(*xs) if self.split_inputs else self.fn(torch.cat(xs, -1))
        return int(y.shape[-1])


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
        td.set(K.out_key(self.name), self.value.expand(*td.batch_size, self.out_dim))
        return td
