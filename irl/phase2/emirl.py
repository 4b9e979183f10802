"""EM-IRL (thesis §5.5): the reward weights under which one RWR update of the experts'
distribution moves it least.  ``d_i = exp(beta (J_omega(theta_i) - max_k J_omega(theta_k)))`` (eq. 5.9,
``beta = 1`` in the thesis; a temperature is added as an option), ``mu_hat(omega) = theta' d / |d|_1``
(eq. 5.11), and ``omega = argmin (mu_hat - mu)' Sigma^-1 (mu_hat - mu)`` on the simplex (eq. 5.10, the
KL divergence of eq. 5.8 for a fixed-covariance Gaussian up to a factor 1/2).  Non-convex: SLSQP from
the simplex centre *(orig)*.  The reported gradient norm is the PGPE one at the solution (a
comparable diagnostic).
"""
from __future__ import annotations

import torch

from ..features import active_features
from .gradients import gaussian_score, pgpe_gradient
from .result import RewardEstimate, diagnostics
from .solvers import em_slsqp

__all__ = ["em_irl"]


def em_irl(theta, Phi, mean, cov, beta: float = 1.0, constant_tol: float = 1e-4,
           unseen_tol: float = 1e-6) -> RewardEstimate:
    """EM-IRL on ``theta [N, P]``, ``Phi [N, K]`` and the experts' distribution ``(mean [P], cov [P, P])``."""
    act = active_features(Phi, constant_tol, unseen_tol)
    Pa = Phi[:, act.mask]
    w = em_slsqp(theta, Pa, mean, torch.linalg.inv(cov), beta)
    M = pgpe_gradient(gaussian_score(theta, mean, cov), Pa)
    d = diagnostics(M, None, w)
    return RewardEstimate(act.expand(torch.as_tensor(w, dtype=torch.float64)), "em_irl", act, d["grad_norm"],
                          info={"beta": float(beta)})
