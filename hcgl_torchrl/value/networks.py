"""Q-functions with a leading run dimension: ``R`` independent approximators evaluated together.

* :class:`StackedMLP` — ``R`` MLPs whose parameters are stacked (``W_l`` ``[R, in, out]``,
  ``b_l`` ``[R, 1, out]``) and applied with batched matrix products (``torch.bmm``).  Run ``r``'s
  output depends only on run ``r``'s parameters and inputs, and any elementwise optimiser (SGD,
  RMSprop, Adam) updates each run as if it were alone.  ``bench.value`` compares it with
  ``torch.func.stack_module_state`` + ``vmap(functional_call)`` (same ``bmm`` underneath); the
  explicit form is kept because it is the faster of the two there (``r25_bmm_net`` / ``r25_vmap_net``).

  With gradients on, the whole MLP is one ``torch.autograd.Function`` (:class:`_StackedMLPFunction`)
  with a hand-written backward (the textbook one: ``dW = h^T g``, ``db = sum g``, ``g <- g W^T``
  masked by the activation's derivative); forward without gradients (target network, acting) and
  the backward's hidden-layer gradients reuse scratch buffers instead of fresh ``[R, N, H]``
  tensors, and bias + ReLU is one fused in-place kernel: at ``R = 25`` the autograd graph of
  ``baddbmm``/``relu`` allocates and sweeps ``[25, 500, 300]`` tensors (15 MB each, out of L2) many
  times per update (the comparison: docs/value.md, "Performance").  The fused ATen kernels are
  private names, used through :mod:`hcgl_torchrl._compat` (plain in-place ops on untested
  versions or with ``HCGL_COMPAT=stock``).  Gradients equal autograd's (tested
  against ``nn.Sequential``).  Not supported through it: ``torch.func`` transforms and double
  backward; the scratch buffers assume one forward/backward at a time per module (no threads).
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

from .. import _compat as compat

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




class _Scratch:
    """Reusable flat buffers by slot (grown to the largest request, viewed to the shape asked).

    Not module state: copies and pickles of the module start empty."""

    def __init__(self):
        self.bufs = {}

    def get(self, slot: int, shape: tuple, dtype: torch.dtype, device=None) -> torch.Tensor:
        n = math.prod(shape)
        buf = self.bufs.get((slot, dtype, device))
        if buf is None or buf.numel() < n:
            buf = self.bufs[(slot, dtype, device)] = torch.empty(n, dtype=dtype, device=device)
        return buf[:n].view(shape)

    def __deepcopy__(self, memo):
        return _Scratch()

    def __getstate__(self):
        return {"bufs": {}}


def _layers(x, weights, biases, activation, scratch, save: bool):
    """The MLP on ``x`` ``[R, N, d]``; returns ``(x1, hidden, q)``.

    Layer forms (each chosen as the fastest for its shape with MKL at one thread, per run of
    ``[500, 4] -> 300 -> 300 -> 9``: docs/value.md, "Performance"):

    * first hidden layer: the bias folded into the product, ``[x, 1] @ [W; b]`` (``x1``, the
      augmented input, is kept for the backward pass, where ``x1^T g`` gives ``dW`` and ``db`` in one
      product), then the activation in place;
    * other hidden layers: ``bmm`` then bias + activation in place (one fused kernel for ReLU);
    * output layer: ``q^T = W^T h^T`` (``[R, out, N]``: faster than ``h @ W`` for a narrow ``out = 9``),
      plus the bias, returned ``[R, N, out]`` contiguous.

    Hidden activations are fresh tensors when ``save`` (kept for the backward pass), else scratch
    buffers (slots 0/1, alternating)."""
    L = len(weights)
    R, N = x.shape[0], x.shape[1]
    x1, hs, h = None, [], x
    for k in range(L - 1):
        shape = (R, N, weights[k].shape[2])
        out = torch.empty(shape, dtype=h.dtype, device=h.device) if save else scratch.get(k % 2, shape, h.dtype, h.device)
        if k == 0:
            x1 = torch.cat([x, x.new_ones(R, N, 1)], 2)
            torch.bmm(x1, torch.cat([weights[0], biases[0]], 1), out=out)
            out.relu_() if activation == "relu" else out.tanh_()
        elif activation == "relu":
            compat.add_relu_(torch.bmm(h, weights[k], out=out), biases[k])
        else:
            torch.bmm(h, weights[k], out=out).add_(biases[k]).tanh_()
        hs.append(out)
        h = out
    q = torch.bmm(weights[-1].transpose(1, 2), h.transpose(1, 2)).transpose(1, 2).add(biases[-1])
    return x1, hs, q.contiguous()


class _StackedMLPFunction(torch.autograd.Function):
    """Forward and backward of :class:`StackedMLP` as one autograd node (no double backward).

    Backward, layer ``k`` from the top with ``g = dLoss/d(pre-activation)``: ``dW_k = h_{k-1}^T g``
    (output layer: ``(g^T h_{k-1})^T``; first layer: from ``[x, 1]^T g``, which also gives
    ``db_0``), ``db_k = sum_n g``, then ``g <- (g W_k^T) * act'(h_{k-1})`` in a scratch buffer."""

    @staticmethod
    def forward(ctx, x, module, *params):
        L = len(params) // 2
        weights, biases = params[:L], params[L:]
        x1, hs, q = _layers(x, weights, biases, module.activation, module._scratch, save=True)
        ctx.save_for_backward(x, x1, *weights, *hs)
        ctx.activation, ctx.scratch, ctx.L = module.activation, module._scratch, L
        return q

    @staticmethod
    @torch.autograd.function.once_differentiable
    def backward(ctx, g):
        L = ctx.L
        saved = ctx.saved_tensors
        x, x1, weights, hs = saved[0], saved[1], saved[2:L + 2], saved[L + 2:]
        gw, gb = [None] * L, [None] * L
        g = g.contiguous()
        gx = None
        d = x.shape[2]
        for k in reversed(range(L)):
            h_in = x if k == 0 else hs[k - 1]
            if k == L - 1:
                gw[k] = torch.bmm(g.transpose(1, 2), h_in).transpose(1, 2).contiguous()
                gb[k] = g.sum(1, keepdim=True)
            elif k == 0:
                gwb = torch.bmm(x1.transpose(1, 2), g)
                gw[k], gb[k] = gwb[:, :d].contiguous(), gwb[:, d:].contiguous()
            else:
                gw[k] = torch.bmm(h_in.transpose(1, 2), g)
                gb[k] = g.sum(1, keepdim=True)
            if k > 0:
                gin = ctx.scratch.get(k % 2, h_in.shape, g.dtype, g.device)
                torch.bmm(g, weights[k].transpose(1, 2), out=gin)
                if ctx.activation == "relu":
                    compat.relu_grad_(gin, h_in)
                else:
                    compat.tanh_grad_(gin, h_in)
                g = gin
            elif ctx.needs_input_grad[0]:
                gx = torch.bmm(g, weights[0].transpose(1, 2))
        return (gx, None, *gw, *gb)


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
        self._scratch = _Scratch()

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
        weights, biases = list(self.weights), list(self.biases)
        h = _as_runs(x.to(weights[0].dtype), self.n_runs, "StackedMLP").contiguous()
        if torch.is_grad_enabled() and (h.requires_grad or any(p.requires_grad for p in weights + biases)):
            q = _StackedMLPFunction.apply(h, self, *weights, *biases)
        else:
            q = _layers(h, weights, biases, self.activation, self._scratch, save=False)[2]
        return q.reshape(_out_shape(x, self.out_dim))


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
