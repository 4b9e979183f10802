"""GIRL (Pirotta & Restelli 2016; thesis §3.12): the reward weights that minimise the norm of the
step-based policy gradient of one known, differentiable expert policy,
``omega = argmin ||grad_theta J(theta, omega)||^2`` on the simplex, with
``grad_theta J = M omega`` from GPOMDP (default) or REINFORCE with their variance-minimising
baselines (:mod:`.gradients`); the scores are the expert model's ``grad log pi(u_t | x_t)``.
"""
from __future__ import annotations

import torch

from ..features import active_features, feature_returns, features_at, time_chunk
from .gradients import GPOMDPAccumulator, reinforce_matrix
from .result import RewardEstimate, diagnostics
from .solvers import simplex_qp

__all__ = ["girl_terms", "solve_girl", "girl"]

ESTIMATORS = ("gpomdp", "reinforce")


def girl_terms(model, demos, theta, action_std, features, gamma: float, estimator: str = "gpomdp",
               baseline: bool = True):
    """``(M [..., P, K], Phi [..., N, K])``: the expert ``pi(u|x) = N(Psi(x) theta, std^2)`` with ``theta
    [..., P]`` (one expert per leading index) acted in ``demos [..., N, T]``; a few steps at a time."""
    if estimator not in ESTIMATORS:
        raise ValueError(f"GIRL estimator must be one of {ESTIMATORS}, got {estimator!r}")
    model.check(demos)
    th = torch.as_tensor(theta, dtype=torch.float64)
    th = th.reshape(*th.shape[:-1], 1, 1, th.shape[-1])
    K = int(features.n_features)
    c = time_chunk(demos, K + model.n_params)
    acc, S = GPOMDPAccumulator(gamma, baseline), None
    for t0 in range(0, demos.horizon, c):
        sl = slice(t0, t0 + c)
        psi = model.score(demos.observation[..., sl, :], demos.action[..., sl, :], th, action_std)
        psi = psi * demos.mask[..., sl].unsqueeze(-1)
        if estimator == "gpomdp":
            acc.add(psi, features_at(demos, features, sl), demos.mask[..., sl])
        else:
            S = psi.sum(-2) if S is None else S + psi.sum(-2)
    Phi = feature_returns(demos, features, gamma)
    M = acc.matrix() if estimator == "gpomdp" else reinforce_matrix(S, Phi, baseline)
    return M, Phi


def solve_girl(M, Phi, constant_tol: float = 1e-4, unseen_tol: float = 1e-6) -> RewardEstimate:
    act = active_features(Phi, constant_tol, unseen_tol)
    Ma = M[:, act.mask]
    w = simplex_qp(Ma)
    d = diagnostics(Ma, None, w)
    return RewardEstimate(act.expand(torch.as_tensor(w, dtype=torch.float64)), "girl", act, d["grad_norm"])


def girl(model, demos, theta, action_std, features, gamma: float, estimator: str = "gpomdp", baseline: bool = True,
         constant_tol: float = 1e-4, unseen_tol: float = 1e-6):
    """GIRL on one dataset (or a list of estimates for leading dimensions)."""
    M, Phi = girl_terms(model, demos, theta, action_std, features, gamma, estimator, baseline)
    if M.ndim == 2:
        return solve_girl(M, Phi, constant_tol, unseen_tol)
    Mf, Pf = M.reshape(-1, *M.shape[-2:]), Phi.reshape(-1, *Phi.shape[-2:])
    return [solve_girl(Mf[i], Pf[i], constant_tol, unseen_tol) for i in range(Mf.shape[0])]
