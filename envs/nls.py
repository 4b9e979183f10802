"""Non-linear system NLS (thesis Appendix A.2; Vlassis et al.).

Thesis dynamics (state ``[x1, x2]``, here stored as ``observation[..., 0]`` and ``[..., 1]``)::

    x2(t+1) = x2(t) + sigmoid(u(t)) - 0.5 + eta2
    x1(t+1) = x1(t) - c * x2(t+1) + eta1

with ``c = 0.2`` (thesis; the original ReLe code uses ``c = 0.1`` and one shared draw
``eta1 = eta2``: ``coupling=0.1, shared_noise=True``).  ``eta ~ N(0, noise_std^2)`` with
``noise_std = 0.02`` (the thesis writes N(0, 0.02); we read the second argument as the standard
deviation, like C++'s ``std::normal_distribution`` in the original).  Reward ``1`` if
``||x(t)|| < 0.1`` else ``0`` (on the state before the transition, as the thesis writes r(t)).
Horizon 80, gamma 0.95, start ``x1 ~ N(1, start_std^2)``, ``x2 = 0`` *(orig)*.
"""
from __future__ import annotations

from dataclasses import dataclass

import torch

from ._base import BatchedEnv

__all__ = ["NLSParams", "NLSEnv"]


@dataclass(frozen=True)
class NLSParams:
    coupling: float = 0.2
    shared_noise: bool = False
    noise_std: float = 0.02
    goal_radius: float = 0.1
    start_mean: float = 1.0
    start_std: float = 0.001
    horizon: int = 80
    gamma: float = 0.95


class NLSEnv(BatchedEnv):
    """Batched NLS.  Observation ``[*B, 2]``, scalar unbounded action ``[*B, 1]``."""

    state_dim = 2
    action_dim = 1

    def __init__(self, batch_size=(1,), *, params: NLSParams | None = None, dtype=None, device="cpu",
                 seed=None, check_finite: bool = True, **overrides):
        self.params = params or NLSParams(**overrides)
        self.horizon, self.gamma = self.params.horizon, self.params.gamma
        super().__init__(batch_size, dtype=dtype, device=device, seed=seed, check_finite=check_finite)

    def _initial_state(self, shape):
        p = self.params
        x = torch.zeros((*shape, 2), dtype=self.dtype_, device=self.device)
        x[..., 0] = p.start_mean + p.start_std * self._randn(*shape)
        return x

    def _dynamics(self, x, u):
        p = self.params
        B = x.shape[:-1]
        if p.shared_noise:
            eta = (p.noise_std * self._randn(*B, 1)).expand(*B, 2)
        else:
            eta = p.noise_std * self._randn(*B, 2)
        reward = (x.norm(dim=-1, keepdim=True) < p.goal_radius).to(x.dtype)
        x2 = x[..., 1:2] + torch.sigmoid(u) - 0.5 + eta[..., 1:2]
        x1 = x[..., 0:1] - p.coupling * x2 + eta[..., 0:1]
        terminated = torch.zeros_like(reward, dtype=torch.bool)
        return torch.cat([x1, x2], dim=-1), reward, terminated
