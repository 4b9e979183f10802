"""Base classes of the parametric policies (thesis §3.7), batched over runs.

Every parameter carries a leading run dimension ``R``: run ``r`` acts with, and is updated from,
its own slice.  Inputs come in one of two layouts:

* **run-major** ``x [R, *M, d]`` (the control block's ``[R, E, d]``, or ``[R, N, d]``); a leading
  size of 1 is broadcast over the runs (the control block's dry run passes ``[1, d]``); outputs are
  ``[R, *M, ...]``;
* **flat** ``x [M, d]`` with ``runs [M]`` (the run of each row), as induced transitions come.

Internally everything runs on the flat layout: parameters are gathered per row with ``runs``.
``features`` is any callable applied to the input first (identity by default); the number of
features is read from ``n_features`` or found by a dry run on zeros.

The flat parameter vector of a run, ``get_params() / set_params()`` ``[R, n_params]``, concatenates
the parameter tensors in ``_param_names`` order, each flattened row-major; gradients of
log-probabilities use the same layout.
"""
from __future__ import annotations

from typing import Callable, Sequence

import torch
from torch import nn

__all__ = ["ParametricPolicy", "StochasticPolicy", "FlatParameters", "as_runs", "flat_layout", "per_run_linear"]


def as_runs(value, n_runs: int, shape: Sequence[int], dtype, name: str) -> torch.Tensor:
    """``value`` (scalar, ``shape`` or ``[R, *shape]``) as an ``[R, *shape]`` tensor."""
    t = torch.as_tensor(value, dtype=dtype)
    shape = tuple(shape)
    if t.shape == (n_runs, *shape):
        return t.clone()
    try:
        return t.expand(shape).unsqueeze(0).expand(n_runs, *shape).clone()
    except RuntimeError:
        raise ValueError(f"{name} must be a scalar, of shape {list(shape)} or of shape "
                         f"{[n_runs, *shape]} (runs first); got {list(t.shape)}") from None


#: ``per_run_linear`` multiplies by every run's weights in one GEMM up to this many output columns
#: (runs x outputs), and gathers each row's weights above it: the GEMM computes every run's product
#: for every row, which wins for a few runs and loses once runs x outputs is large (CPU, 1 thread;
#: the two forms compared: ``python -m bench.policy_gradient``)
PER_RUN_GEMM_MAX_COLUMNS = 16


def per_run_linear(phi: torch.Tensor, W: torch.Tensor, r: torch.Tensor) -> torch.Tensor:
    """``out[n] = phi[n] @ W[r[n]]``: ``phi [N, F]``, ``W [R, F, k]``, ``r [N]`` -> ``[N, k]``.

    With few runs, ``phi @ [W_1 .. W_R]`` (one GEMM) and a pick of the row's run is much cheaper than
    gathering an ``[N, F, k]`` copy of the weights; with many runs the gather is."""
    R, F, k = W.shape
    if R * k <= PER_RUN_GEMM_MAX_COLUMNS:
        if R == 1:
            return phi @ W[0]
        out = (phi @ W.permute(1, 0, 2).reshape(F, R * k)).view(-1, R, k)
        return out[torch.arange(out.shape[0], device=out.device), r]
    return torch.einsum("nf,nfk->nk", phi, W[r])


def flat_layout(x: torch.Tensor, runs: torch.Tensor | None, n_runs: int, owner: str):
    """``(x_flat [N, d], runs [N], unflatten)`` for a run-major ``x [R | 1, *M, d]`` or a flat
    ``x [M, d]`` with ``runs [M]``; ``unflatten`` maps ``[N, ...]`` back to ``[R, *M, ...]``."""
    x = torch.as_tensor(x)
    if runs is not None:
        runs = torch.as_tensor(runs, dtype=torch.long)
        if x.ndim != 2 or runs.shape != x.shape[:1]:
            raise ValueError(f"{owner}: with runs, the input must be [M, d] and runs [M]; got "
                             f"{list(x.shape)} and runs {list(runs.shape)}")
        return x, runs, lambda y: y
    R = n_runs
    if x.ndim < 2 or x.shape[0] not in (1, R):
        raise ValueError(f"{owner}: the input must be [R, ..., d] with R = {R} (or a leading 1, broadcast "
                         f"over runs), or flat [M, d] with runs=; got shape {list(x.shape)}")
    if x.shape[0] != R:
        x = x.expand(R, *x.shape[1:])
    mid = x.shape[1:-1]
    xf = x.reshape(-1, x.shape[-1])
    r = torch.arange(R, device=xf.device).repeat_interleave(xf.shape[0] // R)
    return xf, r, lambda y: y.reshape(R, *mid, *y.shape[1:])


class FlatParameters:
    """Mixin: the flat parameter vector ``[R, n_params]`` of the tensors named in ``_param_names``
    (each ``[R, ...]``, concatenated in order, flattened row-major).  Needs ``n_runs`` and ``dtype``."""

    _param_names: tuple = ()

    # ------------------------------------------------------------------ flat parameter vector
    @property
    def n_params(self) -> int:
        return sum(getattr(self, n)[0].numel() for n in self._param_names)

    def get_params(self) -> torch.Tensor:
        """``[R, n_params]``: every run's parameters, flattened in ``_param_names`` order."""
        if not self._param_names:
            return torch.zeros(self.n_runs, 0, dtype=self.dtype)
        return torch.cat([getattr(self, n).detach().reshape(self.n_runs, -1) for n in self._param_names], -1)

    def set_params(self, theta: torch.Tensor) -> None:
        theta = torch.as_tensor(theta, dtype=self.dtype, device=getattr(self, self._param_names[0]).device
                                if self._param_names else None)
        if theta.shape != (self.n_runs, self.n_params):
            raise ValueError(f"{type(self).__name__}.set_params: expected shape {[self.n_runs, self.n_params]} "
                             f"([R, n_params]), got {list(theta.shape)}")
        i = 0
        with torch.no_grad():
            for n in self._param_names:
                p = getattr(self, n)
                k = p[0].numel()
                p.copy_(theta[:, i:i + k].reshape(p.shape))
                i += k


class ParametricPolicy(FlatParameters, nn.Module):
    """A policy whose parameters have a leading run dimension ``R`` (see the module docstring).

    Args:
        in_dim: size of the raw input ``x`` (``None`` when the policy ignores it).
        out_dim: size of the action.
        n_runs: number of independent runs ``R``.
        features: callable ``x [..., in_dim] -> phi [..., n_features]``; identity when ``None``.
        n_features: size of ``phi``; inferred (``in_dim`` or a dry run) when ``None``.
        dtype: dtype of the parameters and of every computation (actions are cast back to the
            input's dtype).
    """

    def __init__(self, in_dim: int | None, out_dim: int, n_runs: int = 1, features: Callable | None = None,
                 n_features: int | None = None, dtype: torch.dtype = torch.float64):
        super().__init__()
        if not isinstance(n_runs, int) or n_runs <= 0:
            raise ValueError(f"{type(self).__name__}: n_runs must be a positive int, got {n_runs!r}")
        self.in_dim, self.out_dim, self.n_runs, self.dtype = in_dim, int(out_dim), n_runs, dtype
        self.features = features
        self.n_features = self._infer_n_features(n_features)

    def _infer_n_features(self, n_features):
        if n_features is not None:
            return int(n_features)
        if self.features is None:
            if self.in_dim is None:
                raise ValueError(f"{type(self).__name__}: give in_dim (or features and n_features)")
            return int(self.in_dim)
        for attr in ("n_features", "size", "out_dim"):
            v = getattr(self.features, attr, None)
            if isinstance(v, int):
                return v
        if self.in_dim is None:
            raise ValueError(f"{type(self).__name__}: cannot infer the number of features without in_dim; "
                             f"pass n_features")
        with torch.no_grad():
            return int(self.features(torch.zeros(1, self.in_dim, dtype=self.dtype)).shape[-1])

    def _new_param(self, value) -> nn.Parameter:
        return nn.Parameter(value.to(self.dtype), requires_grad=False)

    # ------------------------------------------------------------------ layouts
    def phi(self, x: torch.Tensor) -> torch.Tensor:
        return x if self.features is None else self.features(x).to(self.dtype)

    def _flat(self, x: torch.Tensor, runs: torch.Tensor | None):
        """``(x_flat [N, d], runs [N], unflatten)`` for either input layout."""
        xf, r, unflat = flat_layout(x, runs, self.n_runs, type(self).__name__)
        return xf.to(self.dtype), r, unflat

    def extra_repr(self) -> str:
        return (f"in_dim={self.in_dim}, out_dim={self.out_dim}, n_runs={self.n_runs}, "
                f"n_features={self.n_features}, n_params={self.n_params}")


class StochasticPolicy(ParametricPolicy):
    """A parametric stochastic policy: ``forward(x)`` samples from its own seeded generator.

    Subclasses implement the flat-layout methods ``_mean``, ``_sample``, ``_log_prob`` and
    ``_grad_log_prob`` (closed form).
    """

    def __init__(self, *args, seed: int | None = None, **kwargs):
        super().__init__(*args, **kwargs)
        self.generator = torch.Generator()
        self.generator.manual_seed(int(torch.randint(0, 2**62, ()).item()) if seed is None else int(seed))

    @torch.no_grad()
    def forward(self, x: torch.Tensor, runs: torch.Tensor | None = None) -> torch.Tensor:
        """A sampled action ``u ~ pi(.|x)`` (in ``x``'s dtype)."""
        xf, r, unflat = self._flat(x, runs)
        return unflat(self._sample(xf, r)).to(torch.as_tensor(x).dtype)

    def mean(self, x, runs=None) -> torch.Tensor:
        xf, r, unflat = self._flat(x, runs)
        return unflat(self._mean(xf, r))

    def log_prob(self, x, a, runs=None) -> torch.Tensor:
        """``log pi(a|x)`` ``[R, *M]`` (or ``[M]``)."""
        xf, r, unflat = self._flat(x, runs)
        return unflat(self._log_prob(xf, r, self._flat_action(a, runs)))

    def grad_log_prob(self, x, a, runs=None) -> torch.Tensor:
        """``d log pi(a|x) / d theta`` ``[R, *M, n_params]`` (or ``[M, n_params]``), closed form."""
        xf, r, unflat = self._flat(x, runs)
        return unflat(self._grad_log_prob(xf, r, self._flat_action(a, runs)))

    def _flat_action(self, a, runs) -> torch.Tensor:
        a = torch.as_tensor(a, dtype=self.dtype)
        if runs is None and a.shape[0] == 1 and self.n_runs > 1:
            a = a.expand(self.n_runs, *a.shape[1:])
        return a.reshape(-1, self.out_dim)

    def _randn(self, n: int, k: int) -> torch.Tensor:
        return torch.randn(n, k, generator=self.generator, dtype=self.dtype, device=self.generator.device)
