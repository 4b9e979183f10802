"""Shared pieces of the feature modules: argument checks, the state-dimension selection and the base
class that gives every feature ``in_dim`` / ``n_features`` / ``size`` and dtype-following inputs.

Constants (grids, centres, frequencies) are stored as float64 buffers and cast to the input's dtype
in ``forward``, so float32 and float64 inputs both work with the same module and the output always has
the input's dtype (integer inputs are promoted to ``torch.get_default_dtype()``).
"""
from __future__ import annotations

import math
import operator
from typing import Sequence

import torch
from torch import nn

__all__ = ["FeatureModule", "as_int", "as_int_vector", "as_int_matrix", "as_bounds", "as_box", "as_dims",
           "call_hint", "grid_points", "prod"]


def call_hint(signature: str | None) -> str:
    """The suffix ``; the call is <signature>`` of an error message (empty without a signature)."""
    return f"; the call is {signature}" if signature else ""


def as_int(owner: str, name: str, value, minimum: int = 1, signature: str | None = None) -> int:
    """``value`` as a Python int ``>= minimum``; bools and non-integral numbers are refused (the error
    shows ``signature``, when given, so that an argument passed in the wrong position says so)."""
    if isinstance(value, bool):
        raise ValueError(f"{owner}: {name} must be an integer >= {minimum}, got {value!r}{call_hint(signature)}")
    if isinstance(value, torch.Tensor) and value.numel() == 1 and not value.is_floating_point():
        value = value.item()
    try:
        out = operator.index(value)
    except TypeError:
        raise ValueError(f"{owner}: {name} must be an integer >= {minimum}, got {value!r}"
                         f"{call_hint(signature)}") from None
    if out < minimum:
        raise ValueError(f"{owner}: {name} must be an integer >= {minimum}, got {out}{call_hint(signature)}")
    return out


def as_int_vector(owner: str, name: str, value, length: int, minimum: int = 1,
                  signature: str | None = None) -> tuple[int, ...]:
    """A scalar (broadcast to ``length``) or a sequence of ``length`` integers ``>= minimum``."""
    if isinstance(value, torch.Tensor):
        value = value.tolist()
    if not isinstance(value, (list, tuple)) and not hasattr(value, "__len__"):
        return (as_int(owner, name, value, minimum, signature),) * length
    values = list(value)
    if len(values) != length:
        raise ValueError(f"{owner}: {name} must have one entry per dimension ({length}), got {len(values)}"
                         f"{call_hint(signature)}")
    return tuple(as_int(owner, f"{name}[{i}]", v, minimum, signature) for i, v in enumerate(values))


def as_int_matrix(owner: str, name: str, value, d: int | None = None) -> torch.Tensor:
    """A ``[rows >= 1, d]`` matrix of non-negative integers as int64 (``d=None``: any ``d >= 1``; a vector
    is accepted as one column when ``d == 1``)."""
    shape = f"[n_features, {'d' if d is None else d}]"
    try:
        m = torch.as_tensor(value)
    except (TypeError, ValueError, RuntimeError):
        raise ValueError(f"{owner}: {name} must be a {shape} integer array, got {value!r}") from None
    if m.ndim == 1 and d == 1:
        m = m.unsqueeze(-1)
    if m.ndim != 2 or m.shape[0] == 0 or m.shape[1] == 0 or (d is not None and m.shape[1] != d):
        raise ValueError(f"{owner}: {name} must have shape {shape}, got {list(m.shape)}")
    integral = not m.is_floating_point() or (torch.isfinite(m).all() and torch.equal(m, m.round()))
    if m.dtype == torch.bool or m.is_complex() or not integral:
        raise ValueError(f"{owner}: {name} must be integers")
    if (m < 0).any():
        raise ValueError(f"{owner}: {name} must be >= 0")
    return m.to(torch.long).clone()


def _as_float_vector(owner: str, name: str, value) -> torch.Tensor:
    try:
        t = torch.as_tensor(value, dtype=torch.float64)
    except (TypeError, ValueError, RuntimeError):
        raise ValueError(f"{owner}: {name} must be a number or a vector of numbers, got {value!r}") from None
    if t.ndim > 1:
        raise ValueError(f"{owner}: {name} must be a vector, got shape {list(t.shape)}")
    if not torch.isfinite(t).all():
        raise ValueError(f"{owner}: {name} must be finite, got {t.tolist()}")
    return t.reshape(-1)


def as_bounds(owner: str, low, high) -> tuple[torch.Tensor, torch.Tensor]:
    """``low`` and ``high`` as float64 vectors of equal length with ``low < high`` everywhere (a
    scalar is broadcast to the other's length)."""
    lo, hi = _as_float_vector(owner, "low", low), _as_float_vector(owner, "high", high)
    if lo.numel() == 0:
        raise ValueError(f"{owner}: low must have at least one entry")
    if lo.numel() != hi.numel():
        if lo.numel() == 1:
            lo = lo.expand(hi.numel())
        elif hi.numel() == 1:
            hi = hi.expand(lo.numel())
        else:
            raise ValueError(f"{owner}: low and high must have the same length, got {lo.numel()} and {hi.numel()}")
    if not (lo < hi).all():
        bad = [i for i in range(lo.numel()) if not lo[i] < hi[i]]
        raise ValueError(f"{owner}: high must exceed low in every dimension; it does not in dimension(s) {bad} "
                         f"(low={lo.tolist()}, high={hi.tolist()})")
    return lo.clone(), hi.clone()


def _is_vector(value) -> bool:
    """A list, tuple, 1-D tensor or array (or a config list): not a scalar, a string or a matrix."""
    if isinstance(value, (str, bytes)) or not hasattr(value, "__len__"):
        return False
    return getattr(value, "ndim", 1) == 1


def as_box(owner: str, low, high, signature: str) -> tuple[torch.Tensor, torch.Tensor]:
    """The ``low, high`` of a ``generate`` factory: sequences with one number per dimension (then as
    :func:`as_bounds`).  A scalar is refused naming ``signature``: every factory takes its sizes first,
    then ``low, high``, so a scalar here is a size given in another position."""
    bad = [name for name, v in (("low", low), ("high", high)) if not _is_vector(v)]
    if bad:
        raise ValueError(f"{owner}: {' and '.join(bad)} must be a sequence with one number per dimension, got "
                         f"low={low!r}, high={high!r}{call_hint(signature)}")
    return as_bounds(owner, low, high)


def as_dims(owner: str, dims, d: int, in_dim) -> tuple[tuple[int, ...] | None, int | None]:
    """Check the selected input dimensions and the input size.

    ``dims=None``: the feature reads the whole input, so ``in_dim`` is ``d`` (a different ``in_dim`` is
    an error).  Otherwise ``dims`` lists ``d`` distinct input columns and ``in_dim`` (optional, ``None``
    for "unknown") must exceed the largest of them.
    """
    if in_dim is not None:
        in_dim = as_int(owner, "in_dim", in_dim, minimum=1)
    if dims is None:
        if in_dim is not None and in_dim != d:
            raise ValueError(f"{owner}: in_dim={in_dim} but the feature has {d} dimension(s) and no dims; "
                             f"pass dims=[...] to read {d} of {in_dim} input columns")
        return None, d
    if isinstance(dims, torch.Tensor):
        dims = dims.tolist()
    if not isinstance(dims, Sequence) or isinstance(dims, str):
        raise ValueError(f"{owner}: dims must be a sequence of input column indices, got {dims!r}")
    dims = tuple(as_int(owner, f"dims[{i}]", v, minimum=0) for i, v in enumerate(dims))
    if len(dims) != d:
        raise ValueError(f"{owner}: dims must have one entry per feature dimension ({d}), got {len(dims)}")
    if len(set(dims)) != len(dims):
        raise ValueError(f"{owner}: dims must be distinct, got {list(dims)}")
    if in_dim is not None and max(dims) >= in_dim:
        raise ValueError(f"{owner}: dims={list(dims)} reads column {max(dims)} but in_dim={in_dim}")
    return dims, in_dim


def grid_points(axes: Sequence[torch.Tensor]) -> torch.Tensor:
    """Cartesian product of 1-D ``axes`` as a ``[prod(n_i), d]`` matrix, last dimension fastest
    (row-major, as ``torch.meshgrid(indexing="ij")`` and the thesis's listing of Fourier frequencies)."""
    mesh = torch.meshgrid(*axes, indexing="ij")
    return torch.stack([m.reshape(-1) for m in mesh], dim=-1)


class FeatureModule(nn.Module):
    """Base of the feature modules: ``[..., in_dim] -> [..., n_features]``.

    Attributes:
        in_dim: size of the input's last dimension (``None`` when ``dims`` selects columns of an input
            whose size was not given).
        dims: the input columns the feature reads (``None``: all of them, in order).
        n_features: output size; ``size`` is the same number (MushroomRL's name).
    """

    def __init__(self, owner: str, d: int, dims, in_dim):
        super().__init__()
        # derived (non-persistent) buffers are rebuilt from the loaded ones after load_state_dict
        self.register_load_state_dict_post_hook(_rebuild_after_load)
        self._owner = owner
        self.d = d
        self.dims, self.in_dim = as_dims(owner, dims, d, in_dim)
        self.n_features: int = 0
        self._slice = None
        if self.dims is not None:
            if self.dims == tuple(range(self.dims[0], self.dims[0] + d)):
                self._slice = (self.dims[0], d)  # contiguous: a view, no gather
            else:
                self.register_buffer("_dims_index", torch.tensor(self.dims, dtype=torch.long), persistent=False)

    def _rebuild(self) -> None:
        """Recompute derived buffers from the persistent ones (subclasses; called by ``__init__`` too)."""

    @property
    def size(self) -> int:
        return self.n_features

    def _prepare(self, x: torch.Tensor) -> torch.Tensor:
        """Check the input size, promote integers to the default float dtype, select ``dims``."""
        x = torch.as_tensor(x)
        if x.ndim == 0:
            raise ValueError(f"{self._owner}: input must have a last dimension of size {self.in_dim}, got a scalar")
        n = x.shape[-1]
        if self.in_dim is not None and n != self.in_dim:
            raise ValueError(f"{self._owner}: expected inputs of size {self.in_dim} in the last dimension, "
                             f"got shape {list(x.shape)}")
        if self.dims is not None and n <= max(self.dims):
            raise ValueError(f"{self._owner}: dims={list(self.dims)} needs at least {max(self.dims) + 1} input "
                             f"columns, got shape {list(x.shape)}")
        if not x.is_floating_point():
            x = x.to(torch.get_default_dtype())
        if self.dims is None:
            return x
        if self._slice is not None:
            return x.narrow(-1, *self._slice)
        return x.index_select(-1, self._dims_index)

    def extra_repr(self) -> str:
        dims = "" if self.dims is None else f", dims={list(self.dims)}"
        return f"in_dim={self.in_dim}, n_features={self.n_features}{dims}"


def _rebuild_after_load(module: FeatureModule, incompatible_keys) -> None:
    module._rebuild()


def prod(values) -> int:
    return int(math.prod(values))
