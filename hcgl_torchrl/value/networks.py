"""Q-functions with a leading run dimension: ``R`` independent approximators evaluated together.

* :class:`StackedMLP` — ``R`` MLPs whose parameters are stacked (``W_l`` ``[R, in, out]``,
  ``b_l`` ``[R, 1, out]``) and applied with batched matrix products (``torch.baddbmm``).  Run ``r``'s
  output depends only on run ``r``'s parameters and inputs, and any elementwise optimiser (SGD,
  RMSprop, Adam) updates each run as if it were alone.  ``bench.value`` compares it with
  ``torch.func.stack_module_state`` + ``vmap(functional_call)`` (same ``bmm`` underneath): the
  explicit form measured slightly faster.
* :class:`LinearQ` — ``Q(x, .) = phi(x)^T W_r`` with ``W`` ``[R, F, A]`` (zeros at start), for
  Q(lambda) with tile features (``phi``: e.g. :class:`hcgl_torchrl.features.Tiles` with one-hot
  output, as the learner's ``features`` or as a function block in front of the control block).

Inputs are ``[R, *B, d]``; with ``R = 1`` any leading shape is accepted (the graph's dry runs).
"""
from __future__ import annotations

import math
from typing import Callable, Sequence

import torch
from torch import nn

__all__ = ["StackedMLP", "LinearQ"]


def _as_runs(x: torch.Tensor, n_runs: int, who: str) -> torch.Tensor:
    """``[R, *B, d]`` -> ``[R, N, d]`` (``R = 1``: everything is run 0)."""
    if x.ndim >= 2 and x.shape[0] == n_runs:
        return x.reshape(n_runs, -1, x.shape[-1])
    if n_runs == 1:
        return x.reshape(1, -1, x.shape[-1])
    raise ValueError(f"{who}: input of shape {list(x.shape)} has no leading run dimension of size {n_runs}; "
                     f"pass [R, *B, d] with R = {n_runs}")


def _out_shape(x: torch.Tensor, n: int) -> tuple:
    return (*x.shape[:-1], n)


class StackedMLP(nn.Module):
    """``R`` independent MLPs ``in_dim -> hidden... -> out_dim`` (ReLU or tanh between layers).

    Each run's layers are initialised like ``nn.Linear`` (``U(-1/sqrt(fan_in), 1/sqrt(fan_in))`` for
    weights and biases), drawn from a generator seeded with ``seed`` (run ``r`` gets its own draws).
    """

    def __init__(self, n_runs: int, in_dim: int, out_dim: int, hidden: Sequence[int] = (300, 300),
                 activation: str = "relu", seed: int = 0, dtype: torch.dtype = torch.float32):
        super().__init__()
        if activation not in ("relu", "tanh"):
            raise ValueError(f"StackedMLP: activation must be 'relu' or 'tanh', got {activation!r}")
        self.n_runs, self.in_dim, self.out_dim = int(n_runs), int(in_dim), int(out_dim)
        self.activation = activation
        sizes = [self.in_dim, *map(int, hidden), self.out_dim]
        g = torch.Generator().manual_seed(int(seed))
        self.weights, self.biases = nn.ParameterList(), nn.ParameterList()
        for fan_in, fan_out in zip(sizes[:-1], sizes[1:]):
            bound = 1.0 / math.sqrt(fan_in)
            w = (torch.rand(self.n_runs, fan_in, fan_out, generator=g, dtype=dtype) * 2 - 1) * bound
            b = (torch.rand(self.n_runs, 1, fan_out, generator=g, dtype=dtype) * 2 - 1) * bound
            self.weights.append(nn.Parameter(w))
            self.biases.append(nn.Parameter(b))

    @classmethod
    def from_sequentials(cls, nets: Sequence[nn.Sequential], activation: str = "relu") -> "StackedMLP":
        """Stack ``R`` ``nn.Sequential`` MLPs (``Linear``/activation alternating) with their weights."""
        linears = [[m for m in net if isinstance(m, nn.Linear)] for net in nets]
        sizes = [linears[0][0].in_features] + [lin.out_features for lin in linears[0]]
        out = cls(len(nets), sizes[0], sizes[-1], sizes[1:-1], activation, dtype=linears[0][0].weight.dtype)
        with torch.no_grad():
            for k in range(len(sizes) - 1):
                out.weights[k].copy_(torch.stack([lins[k].weight.T for lins in linears]))
                out.biases[k].copy_(torch.stack([lins[k].bias for lins in linears]).unsqueeze(1))
        return out

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        h = _as_runs(x.to(self.weights[0].dtype), self.n_runs, "StackedMLP")
        last = len(self.weights) - 1
        for k, (w, b) in enumerate(zip(self.weights, self.biases)):
            h = torch.baddbmm(b, h, w)
            if k < last:
                h = torch.relu_(h) if self.activation == "relu" else torch.tanh(h)
        return h.reshape(_out_shape(x, self.out_dim))


class LinearQ(nn.Module):
    """``Q_r(x, u) = phi(x)^T W[r, :, u]``; ``features`` maps the block state to ``phi`` (identity
    when ``None``: the state already is the feature vector)."""

    def __init__(self, n_runs: int, n_features: int, n_actions: int, features: Callable | None = None,
                 dtype: torch.dtype = torch.float32):
        super().__init__()
        self.n_runs, self.n_features, self.out_dim = int(n_runs), int(n_features), int(n_actions)
        self.features = features
        self.weight = nn.Parameter(torch.zeros(self.n_runs, self.n_features, self.out_dim, dtype=dtype))

    def phi(self, x: torch.Tensor) -> torch.Tensor:
        phi = x if self.features is None else self.features(x)
        if phi.shape[-1] != self.n_features:
            raise ValueError(f"LinearQ: features have size {phi.shape[-1]}, expected n_features = {self.n_features}")
        return phi.to(self.weight.dtype)

    def q_of_phi(self, phi: torch.Tensor) -> torch.Tensor:
        return torch.bmm(_as_runs(phi, self.n_runs, "LinearQ"), self.weight).reshape(_out_shape(phi, self.out_dim))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.q_of_phi(self.phi(x))
