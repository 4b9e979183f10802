"""Linear Quadratic Regulator (thesis Appendix A.1) and its IRL reward family (thesis §5.6.1).

Dynamics ``x(t+1) = A x(t) + B u(t)``, reward ``r(t) = -x(t)' Q x(t) - u(t)' R u(t)`` (on the state
*before* the transition, as in the thesis formula), no absorbing state, horizon 50, gamma 0.9.

The IRL experiments parametrise the reward linearly (thesis §5.6.1, the original code's family): ``Q(omega) = sum_k omega_k Q_k``
and ``R(omega) = sum_k omega_k R_k`` with ``Q_k`` diagonal, 0.9 at ``(k, k)`` and 0.1 elsewhere on the
diagonal, and ``R_k`` diagonal, 0.1 at ``(k, k)`` and 0.9 elsewhere.  :func:`lqr_irl_matrices` builds
them and :meth:`LQREnv.reward_features` gives the per-``k`` rewards ``-x'Q_k x - u'R_k u``.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Sequence

import torch

from ._base import BatchedEnv

__all__ = ["LQRParams", "LQREnv", "lqr_irl_matrices", "riccati_gain", "linear_policy_return"]


def lqr_irl_matrices(dim: int, omega: Sequence[float] | None = None, dtype=torch.float64):
    """The IRL basis ``(Q_k, R_k)`` stacked as ``[dim, dim, dim]`` tensors, or, with ``omega``,
    the weighted matrices ``(Q(omega), R(omega))``."""
    on_k = torch.eye(dim, dtype=torch.bool)  # row k: True at position k
    Qk = torch.diag_embed(torch.where(on_k, torch.tensor(0.9, dtype=dtype), torch.tensor(0.1, dtype=dtype)))
    Rk = torch.diag_embed(torch.where(on_k, torch.tensor(0.1, dtype=dtype), torch.tensor(0.9, dtype=dtype)))
    if omega is None:
        return Qk, Rk
    w = torch.as_tensor(omega, dtype=dtype)
    if w.shape != (dim,):
        raise ValueError(f"omega must have shape [{dim}], got {list(w.shape)}")
    return torch.einsum("k,kij->ij", w, Qk), torch.einsum("k,kij->ij", w, Rk)


@dataclass(frozen=True)
class LQRParams:
    """Physics of the LQR.  ``A``, ``B``, ``Q``, ``R`` default to identities of size ``dim``.

    ``start="fixed"`` starts every coordinate at ``x0`` (10, the IRL protocol); ``start="uniform"``
    draws each coordinate uniformly in ``[-start_range, start_range]`` (3, *orig*).
    """

    dim: int = 2
    A: Sequence | None = None
    B: Sequence | None = None
    Q: Sequence | None = None
    R: Sequence | None = None
    start: str = "fixed"
    x0: float = 10.0
    start_range: float = 3.0
    horizon: int = 50
    gamma: float = 0.9
    extra: dict = field(default_factory=dict)

    def matrices(self, dtype=torch.float64):
        out = []
        for name, m in (("A", self.A), ("B", self.B), ("Q", self.Q), ("R", self.R)):
            t = torch.eye(self.dim, dtype=dtype) if m is None else torch.as_tensor(m, dtype=dtype)
            if t.shape != (self.dim, self.dim):
                raise ValueError(f"LQRParams.{name} must be a {self.dim}x{self.dim} matrix, got shape "
                                 f"{list(t.shape)}")
            out.append(t)
        return out


class LQREnv(BatchedEnv):
    """Batched LQR.  Observation: the state ``x`` ``[*B, dim]``; action ``u`` ``[*B, dim]`` (unbounded)."""

    def __init__(self, batch_size=(1,), *, params: LQRParams | None = None, dtype=None, device="cpu",
                 seed=None, check_finite: bool = True, **overrides):
        params = params or LQRParams(**overrides)
        if params.dim <= 0:
            raise ValueError(f"LQRParams.dim must be a positive int, got {params.dim}")
        if params.start not in ("fixed", "uniform"):
            raise ValueError(f"LQRParams.start must be 'fixed' or 'uniform', got {params.start!r}")
        self.params = params
        self.state_dim = self.action_dim = params.dim
        self.horizon, self.gamma = params.horizon, params.gamma
        super().__init__(batch_size, dtype=dtype, device=device, seed=seed, check_finite=check_finite)
        A, B, Q, R = (m.to(self.dtype_).to(self.device) for m in params.matrices())
        self.A, self.B, self.Q, self.R = A, B, Q, R

    def _initial_state(self, shape):
        p = self.params
        if p.start == "fixed":
            return torch.full((*shape, p.dim), p.x0, dtype=self.dtype_, device=self.device)
        return (2 * self._rand(*shape, p.dim) - 1) * p.start_range

    def _dynamics(self, x, u):
        reward = -(torch.einsum("...i,ij,...j->...", x, self.Q, x)
                   + torch.einsum("...i,ij,...j->...", u, self.R, u)).unsqueeze(-1)
        x_next = x @ self.A.T + u @ self.B.T
        terminated = torch.zeros_like(reward, dtype=torch.bool)
        return x_next, reward, terminated

    def reward_features(self, x: torch.Tensor, u: torch.Tensor) -> torch.Tensor:
        """Per-basis rewards ``-x'Q_k x - u'R_k u`` of shape ``[..., dim]`` (the IRL family)."""
        Qk, Rk = lqr_irl_matrices(self.params.dim, dtype=x.dtype)
        return -(torch.einsum("...i,kij,...j->...k", x, Qk.to(x.device), x)
                 + torch.einsum("...i,kij,...j->...k", u, Rk.to(u.device), u))


def riccati_gain(A, B, Q, R, gamma: float) -> torch.Tensor:
    """Optimal stationary gain ``K`` of ``u = -K x`` for the discounted LQR (discounted DARE,
    solved by scipy on ``sqrt(gamma) A``, ``sqrt(gamma) B``)."""
    import numpy as np
    import scipy.linalg

    A, B, Q, R = (np.asarray(torch.as_tensor(m, dtype=torch.float64)) for m in (A, B, Q, R))
    g = np.sqrt(gamma)
    P = scipy.linalg.solve_discrete_are(g * A, g * B, Q, R)
    return torch.as_tensor(gamma * np.linalg.solve(R + gamma * B.T @ P @ B, B.T @ P @ A))


def linear_policy_return(M: torch.Tensor, x0: float = 10.0, horizon: int = 50, gamma: float = 0.9,
                         A=None, B=None, Q=None, R=None) -> torch.Tensor:
    """Exact return of the deterministic ``u = M x`` (``M [..., d_u, d]``, autograd-able) from
    ``x0`` in every coordinate (identities by default); ``[...]``."""
    d = M.shape[-1]
    eye = torch.eye(d, dtype=M.dtype)
    A, B, Q, R = (eye if m is None else torch.as_tensor(m, dtype=M.dtype) for m in (A, B, Q, R))
    x = torch.full((*M.shape[:-2], d), x0, dtype=M.dtype)
    J = torch.zeros(M.shape[:-2], dtype=M.dtype)
    for t in range(horizon):
        u = torch.einsum("...ij,...j->...i", M, x)
        J = J - gamma ** t * (torch.einsum("...i,ij,...j->...", x, Q, x) + torch.einsum("...i,ij,...j->...", u, R, u))
        x = x @ A.T + u @ B.T
    return J
