"""Deterministic parametrised policies (thesis §3.7, "limit case" of stochastic ones), batched over runs.

Both act with their own parameters (``forward(x)``, runs first as in :mod:`.base`) or with per-row
parameters ``act_with(x [*B, d], theta [*B, n_params])``: the form black-box learners use, where
each environment acts with the parameters drawn at the start of its induced episode
(:class:`~hcgl_torchrl.policies.black_box.BlackBoxPolicy`).
"""
from __future__ import annotations

import torch

from .base import ParametricPolicy, as_runs, per_run_linear

__all__ = ["LinearPolicy", "ProportionalPolicy"]


class LinearPolicy(ParametricPolicy):
    """``u = W' phi(x)``, ``W [R, n_features, out_dim]`` (flattened row-major as the parameters)."""

    _param_names = ("W",)

    def __init__(self, in_dim, out_dim, *, n_runs=1, features=None, n_features=None, weights=None,
                 dtype=torch.float64):
        super().__init__(in_dim, out_dim, n_runs, features, n_features, dtype=dtype)
        w = 0.0 if weights is None else weights
        self.W = self._new_param(as_runs(w, n_runs, (self.n_features, self.out_dim), dtype, "weights"))

    def forward(self, x, runs=None):
        xf, r, unflat = self._flat(x, runs)
        u = per_run_linear(self.phi(xf), self.W, r)
        return unflat(u).to(torch.as_tensor(x).dtype)

    def act_with(self, x: torch.Tensor, theta: torch.Tensor) -> torch.Tensor:
        phi = self.phi(x.to(self.dtype))
        W = theta.to(self.dtype).reshape(*theta.shape[:-1], self.n_features, self.out_dim)
        return torch.einsum("...f,...fk->...k", phi, W).to(x.dtype)


class ProportionalPolicy(ParametricPolicy):
    """``u = |k| * phi(x)`` elementwise, with the gain forced positive (the ship's low level on the
    heading error: ``features=lambda e: e[..., :1]``).  Parameters: ``k [R, out_dim]``; the feature
    size must equal ``out_dim``."""

    _param_names = ("k",)

    def __init__(self, in_dim, out_dim=None, *, gains=1.0, n_runs=1, features=None, n_features=None,
                 dtype=torch.float64):
        out_dim = out_dim if out_dim is not None else (n_features or in_dim)
        super().__init__(in_dim, out_dim, n_runs, features, n_features, dtype=dtype)
        if self.n_features != self.out_dim:
            raise ValueError(f"ProportionalPolicy: phi(x) has {self.n_features} entries but out_dim is "
                             f"{self.out_dim}; u = |k| * phi(x) needs them equal")
        self.k = self._new_param(as_runs(gains, n_runs, (self.out_dim,), dtype, "gains"))

    def forward(self, x, runs=None):
        xf, r, unflat = self._flat(x, runs)
        return unflat(self.k[r].abs() * self.phi(xf)).to(torch.as_tensor(x).dtype)

    def act_with(self, x: torch.Tensor, theta: torch.Tensor) -> torch.Tensor:
        return (theta.to(self.dtype).abs() * self.phi(x.to(self.dtype))).to(x.dtype)
