"""SCIRL: Structured Classification-based Inverse Reinforcement Learning (Klein, Geist, Piot,
Pietquin, NIPS 2012; thesis §2.4 and §5.6.3), for finite (binned) actions.

For a reward ``R_theta(s) = theta' phi(s)`` the expert's action-value function is
``Q_theta(s, a) = theta' mu_E(s, a)`` with the expert's feature expectation
``mu_E(s, a) = E[sum_t gamma^t phi(s_t) | s_0 = s, a_0 = a, pi_E]``.  SCIRL uses it as the score
function of the structured large-margin classifier (:func:`~.common.large_margin`, SCIRL eq. 6):

    theta = argmin 1/M sum_i [ max_a (theta' mu(s_i, a) + l(s_i, a)) - theta' mu(s_i, a_i) ] + lam/2 ||theta||^2,

and returns ``R_theta``.  ``mu_E`` must be estimated from the demonstrations:

* at the expert's action, by the Monte Carlo return of the features along the demonstration,
  ``mu(s_t, a_t) = sum_{j >= t} gamma^(j - t) phi(x_j, u_j, x_{j+1})`` (a reverse discounted cumulative
  sum; Klein et al. use LSTD-mu or Monte Carlo);
* at the other actions, by the paper's heuristic ``mu(s, a) = gamma mu(s, a_E(s))`` for
  ``a != a_E(s)`` ("taking a non-expert action delays the expert's future by one step").

With this heuristic the score of every non-expert action is ``gamma`` times the expert's, so the
criterion reduces to ``1/M sum_i max(0, 1 - (1 - gamma) theta' mu_i) + lam/2 ||theta||^2``: the
expert's actions no longer enter, only its discounted state visitation.  This is the heuristic the
thesis blames for SCIRL's failure on the ship (§5.6.3).  Memory is ``O(M K)``: ``mu`` at every step.
The classifier reads ``mu`` through :class:`~.common.StepMatrix`: with tile features a trajectory's
remaining discounted visits touch few tiles, so ``mu`` is mostly zeros and is kept as its nonzeros.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import torch

from .common import ActionBins, StepData, StepMatrix, large_margin

__all__ = ["SCIRLResult", "scirl", "mc_feature_expectations"]


@dataclass
class SCIRLResult:
    """``omega [K]`` (= ``theta``), the classifier's accuracy on the expert's actions (ties count as
    misses) and its large-margin objective."""

    omega: torch.Tensor
    accuracy: float
    objective: float
    info: dict = field(default_factory=dict)


def mc_feature_expectations(phi: torch.Tensor, data: StepData, gamma: float) -> torch.Tensor:
    """``mu_t = phi_t + gamma mu_{t+1}`` within each trajectory, ``[M, K]`` (steps of ``data`` are
    grouped by trajectory in time order, as :func:`~.common.step_data` builds them)."""
    if phi.shape[0] != data.n_steps:
        raise ValueError(f"mc_feature_expectations: {phi.shape[0]} feature rows for {data.n_steps} steps")
    same = torch.zeros(data.n_steps, dtype=torch.bool)
    same[:-1] = (data.traj[1:] == data.traj[:-1]) & (data.t[1:] == data.t[:-1] + 1)
    mu = phi.clone()
    # backward recursion over the time index, vectorised over trajectories: process steps by
    # decreasing t; step i takes gamma * mu[i + 1] when the next row continues its trajectory
    order = torch.argsort(data.t, descending=True, stable=True)
    t_sorted = data.t[order]
    bounds = torch.unique_consecutive(t_sorted, return_counts=True)[1].cumsum(0)
    start = 0
    for stop in bounds.tolist():
        idx = order[start:stop]
        cont = idx[same[idx]]
        if cont.numel():
            mu[cont] += float(gamma) * mu[cont + 1]
        start = stop
    return mu


def scirl(data: StepData, reward_features, bins: ActionBins, gamma: float, lam: float = 1e-3,
          iterations: int = 300, heuristic: bool = True) -> SCIRLResult:
    """SCIRL on the expert steps ``data`` (see the module docstring).

    ``heuristic=False`` is only defined here for data where ``mu`` at non-expert actions is not needed
    (it raises): expert-only demonstrations give no other estimate."""
    if not heuristic:
        raise ValueError("scirl: expert-only demonstrations give mu(s, a) only at the expert's action; the "
                         "heuristic mu(s, a) = gamma mu(s, a_E) is the paper's way to fill the others (heuristic=True)")
    if not 0 < float(gamma) < 1:
        raise ValueError(f"scirl: gamma must be in (0, 1) (the heuristic's margin is (1 - gamma) theta' mu), got {gamma!r}")
    A_n = bins.n
    phi = reward_features(data.x, data.u, data.x_next).to(torch.float64)         # [M, K]
    mu = mc_feature_expectations(phi, data, gamma)
    del phi
    K = mu.shape[1]
    X = StepMatrix(mu)
    del mu
    lab = data.label.long()
    coef = torch.full((data.n_steps, A_n), float(gamma), dtype=torch.float64)
    coef.scatter_(1, lab.unsqueeze(1), 1.0)                                       # mu(s_i, a) = coef_ia mu_i

    def scores(theta):
        return X.matvec(theta).unsqueeze(1) * coef

    def psi_diff(a_star):
        c = coef.gather(1, a_star.unsqueeze(1))[:, 0] - 1.0                       # gamma - 1 or 0
        return X.rmatvec(c)

    theta, obj, _ = large_margin(scores, psi_diff, lab, (K,), lam, iterations)
    q = scores(theta)
    top = q.max(1).values
    acc = float(((q.gather(1, lab.unsqueeze(1))[:, 0] >= top) & ((q >= top.unsqueeze(1)).sum(1) == 1)).double().mean())
    return SCIRLResult(theta, acc, obj, {"n_steps": data.n_steps})
