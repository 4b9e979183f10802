"""Reward features ``phi(x, u, x')`` (thesis §3.12: ``R_omega(x, u, x') = phi(x, u, x')' omega``) as
modules, the per-trajectory discounted feature returns ``Phi_i = sum_t gamma^t phi(x_t, u_t, x_{t+1})``
(so ``J_omega(tau_i) = Phi_i' omega``), and the *(orig)* pre-processing that drops features which
are constant across trajectories or (nearly) never seen.

A reward-feature module is any ``nn.Module`` with ``n_features`` and
``forward(x [..., d_x], u [..., d_u], x_next [..., d_x]) -> [..., n_features]``:

* :class:`StateFeatures` wraps a feature module of :mod:`hcgl_torchrl.features` (RBFs, tiles, ...)
  evaluated on the state ``x`` (``on="state"``, where the thesis environments give their reward) or
  on the next state (``on="next"``);
* experiment-specific families live with their experiment (the LQR family of thesis §5.6.1:
  :class:`irl.experiments.lqr.LQRFeatures`).
"""
from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn

from .errors import DemonstrationError

__all__ = ["StateFeatures", "features_at", "time_chunk", "step_features", "feature_returns",
           "ActiveFeatures", "active_features"]


class StateFeatures(nn.Module):
    """``phi(x, u, x') = f(x)`` (``on="state"``) or ``f(x')`` (``on="next"``) for a state-feature
    module ``f`` (e.g. ``GaussianRBF.generate([5, 5], [-3, -3], [3, 3])``)."""

    def __init__(self, features: nn.Module, on: str = "state"):
        super().__init__()
        if on not in ("state", "next"):
            raise ValueError(f"StateFeatures: on must be 'state' or 'next', got {on!r}")
        self.features, self.on = features, on
        n = getattr(features, "n_features", None)
        if not isinstance(n, int):
            raise ValueError(f"StateFeatures: {type(features).__name__} has no integer n_features")
        self.n_features = n
        self.in_dim = getattr(features, "in_dim", None)

    def forward(self, x, u, x_next):
        return self.features(x if self.on == "state" else x_next)

    def extra_repr(self) -> str:
        return f"on={self.on!r}, n_features={self.n_features}"


def features_at(demos, features: nn.Module, sl: slice) -> torch.Tensor:
    """``phi`` at the steps ``sl`` of every trajectory, ``[..., N, len(sl), K]``, zero at padded steps;
    a module that does not fit the demonstrations raises a :class:`~irl.errors.DemonstrationError`."""
    x, u, x2 = (v[..., sl, :] for v in (demos.observation, demos.action, demos.next_observation))
    try:
        phi = features(x, u, x2)
    except (ValueError, RuntimeError, IndexError) as err:
        raise DemonstrationError(
            f"reward features {type(features).__name__} do not fit the demonstrations from {demos.source} "
            f"(observation size {demos.obs_dim}, action size {demos.action_dim}): {err}") from err
    n = getattr(features, "n_features", None)
    if phi.shape[:-1] != x.shape[:-1] or (isinstance(n, int) and phi.shape[-1] != n):
        raise DemonstrationError(f"reward features {type(features).__name__} returned shape {list(phi.shape)}; "
                                 f"expected {[*x.shape[:-1], n]}")
    phi = torch.where(demos.mask[..., sl].unsqueeze(-1), phi.to(torch.float64), 0.0)
    if not bool(torch.isfinite(phi).all()):
        raise DemonstrationError(f"reward features {type(features).__name__} are NaN or infinite on the "
                                 f"demonstrations from {demos.source}")
    return phi


def time_chunk(demos, K: int, budget: int = 1 << 22) -> int:
    """Steps per chunk so that ``[..., N, chunk, K]`` holds about ``budget`` numbers."""
    per_step = max(demos.mask[..., 0].numel() * max(K, 1), 1)
    return max(1, min(demos.horizon, budget // per_step))


def step_features(demos, features: nn.Module) -> torch.Tensor:
    """``phi(x_t, u_t, x_{t+1})`` at every step, ``[..., N, T, K]`` (zero at padded steps).

    A feature module that does not fit the demonstrations raises a
    :class:`~irl.errors.DemonstrationError` naming both sizes."""
    return features_at(demos, features, slice(None))


def feature_returns(demos, features: nn.Module, gamma: float) -> torch.Tensor:
    """``Phi_i = sum_t gamma^t phi_t`` per trajectory, ``[..., N, K]`` (a few steps at a time, so the
    per-step features of all trajectories are never held at once)."""
    if not 0.0 < float(gamma) <= 1.0:
        raise ValueError(f"gamma must be in (0, 1], got {gamma!r}")
    K = int(getattr(features, "n_features", 1) or 1)
    c = time_chunk(demos, K)
    out = None
    for t0 in range(0, demos.horizon, c):
        phi = features_at(demos, features, slice(t0, t0 + c))
        disc = float(gamma) ** torch.arange(t0, t0 + phi.shape[-2], dtype=torch.float64)
        part = torch.einsum("...tk,t->...k", phi, disc)
        out = part if out is None else out + part
    return out


@dataclass
class ActiveFeatures:
    """Which reward features take part in phase 2 (``mask [K]``) and why the others were dropped."""

    mask: torch.Tensor
    constant: list
    unseen: list

    @property
    def index(self) -> torch.Tensor:
        return self.mask.nonzero()[:, 0]

    def expand(self, omega_active: torch.Tensor) -> torch.Tensor:
        """Weights over the active features -> weights over all features (0 for dropped ones)."""
        out = omega_active.new_zeros(*omega_active.shape[:-1], self.mask.numel())
        out[..., self.mask] = omega_active
        return out


def active_features(Phi: torch.Tensor, constant_tol: float = 1e-4, unseen_tol: float = 1e-6) -> ActiveFeatures:
    """*(orig)* pre-processing of the feature returns ``Phi [N, K]``: drop a feature whose return
    varies by at most ``constant_tol`` across trajectories (it cannot tell policies apart) or whose
    mean return, in the unit-normalised mean vector, is at most ``unseen_tol`` in magnitude (the
    trajectories never reach it).  Raises if no feature is left."""
    if Phi.ndim != 2:
        raise ValueError(f"active_features: Phi must be [N, K], got {list(Phi.shape)}")
    rng = Phi.max(0).values - Phi.min(0).values
    mu = Phi.mean(0)
    mu = mu / mu.norm().clamp_min(torch.finfo(mu.dtype).tiny)
    constant = rng <= constant_tol
    unseen = mu.abs() <= unseen_tol
    mask = ~(constant | unseen)
    if not bool(mask.any()):
        raise DemonstrationError(
            f"every reward feature is constant across the {Phi.shape[0]} trajectories (range <= {constant_tol}) "
            f"or never reached: the data cannot rank reward weights; use features that vary along the "
            f"demonstrations, or lower irl.drop.constant_tol")
    return ActiveFeatures(mask, constant.nonzero()[:, 0].tolist(), (unseen & ~constant).nonzero()[:, 0].tolist())
