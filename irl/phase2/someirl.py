"""SOME-IRL phase 2 (thesis §5.3-5.4): the reward weights that make the experts' parameter
distribution a stationary point (and, optionally, a maximum) of the expected return.

``grad_mu J(omega) = M omega`` with the PGPE matrix ``M [P, K]`` (the thesis's ``grad Phi``, computed
once, :func:`~.gradients.pgpe_gradient`), so eq. 5.4 is the QP ``min omega' M'M omega`` on the
simplex.  ``constraint=``:

* ``"none"``: plain SOME-IRL;
* ``"hessian"``: ``lambda_max(H(omega)) <= -eps`` (eq. 5.6 with the soft threshold, an SDP; *orig*
  ``eps = 0.05``);
* ``"curvature"``: ``g'Hg <= -eps`` (eq. 5.7 with ``K = -eps``; *orig* ``eps = 0.025``), solved locally
  with a bounded number of SLSQP runs (:mod:`.curvature`); the estimate's ``info["solver_status"]``
  says how the bound was met.

The variance of ``p(theta | rho)`` is fixed (§5.4.1): ``rho`` is the mean only.  Reward features that
are constant across trajectories or never reached are dropped first (*orig*) and get weight 0.
"""
from __future__ import annotations

import torch

from ..features import active_features
from .gradients import gaussian_score, pgpe_gradient, pgpe_hessian
from .result import RewardEstimate, diagnostics
from .curvature import curvature_slsqp
from .solvers import hessian_sdp, simplex_qp

__all__ = ["CONSTRAINTS", "DEFAULT_EPS", "some_irl_terms", "solve_some_irl", "some_irl"]

CONSTRAINTS = ("none", "hessian", "curvature")
DEFAULT_EPS = {"hessian": 0.05, "curvature": 0.025}


def some_irl_terms(theta, Phi, mean, cov, baseline: str = "optimal", hessian: bool = False):
    """``(M [..., P, K], H [..., K, P, P] or None)`` from ``theta [..., N, P]``, ``Phi [..., N, K]`` and the
    distribution ``(mean [..., P], cov [..., P, P])``; leading dimensions are independent problems."""
    s = gaussian_score(theta, mean, cov)
    M = pgpe_gradient(s, Phi, baseline)
    H = pgpe_hessian(s, torch.linalg.inv(cov), Phi, baseline) if hessian else None
    return M, H


def solve_some_irl(M, H, Phi, constraint: str = "none", eps: float | None = None, constant_tol: float = 1e-4,
                   unseen_tol: float = 1e-6, max_iter: int = 200) -> RewardEstimate:
    """Phase 2 for one problem (``M [P, K]``, ``H [K, P, P]`` or None, ``Phi [N, K]`` for the feature
    pre-processing); ``max_iter`` bounds the curvature heuristic's SLSQP runs."""
    if constraint not in CONSTRAINTS:
        raise ValueError(f"constraint must be one of {CONSTRAINTS}, got {constraint!r}")
    if constraint != "none" and H is None:
        raise ValueError(f"the {constraint} constraint needs the Hessian terms (some_irl_terms(..., hessian=True))")
    act = active_features(Phi, constant_tol, unseen_tol)
    Ma = M[:, act.mask]
    Ha = None if H is None else H[act.mask]
    eps = DEFAULT_EPS.get(constraint) if eps is None else float(eps)
    info = {"eps": eps} if constraint != "none" else {}
    if constraint == "none":
        w = simplex_qp(Ma)
    elif constraint == "hessian":
        w = hessian_sdp(Ma, Ha, eps)
    else:
        sol = curvature_slsqp(Ma, Ha, -eps, max_iter=max_iter)
        w = sol.omega
        info.update(solver_status=sol.describe(), solver_iterations=sol.iterations)
    omega = act.expand(torch.as_tensor(w, dtype=torch.float64))
    d = diagnostics(Ma, Ha, w)
    name = "some_irl" if constraint == "none" else f"some_irl_{constraint}"
    return RewardEstimate(omega, name, act, d["grad_norm"], d["hessian_eigenvalues"], d["curvature"], info)


def some_irl(theta, Phi, mean, cov, constraint: str = "none", eps: float | None = None, baseline: str = "optimal",
             constant_tol: float = 1e-4, unseen_tol: float = 1e-6):
    """SOME-IRL phase 2 on ``theta [N, P]`` (the trajectories' policy parameters), ``Phi [N, K]`` and the
    experts' distribution; with leading dimensions, a list of estimates (one per problem)."""
    M, H = some_irl_terms(theta, Phi, mean, cov, baseline, hessian=True)
    if M.ndim == 2:
        return solve_some_irl(M, H, Phi, constraint, eps, constant_tol, unseen_tol)
    Mf, Hf, Pf = M.reshape(-1, *M.shape[-2:]), H.reshape(-1, *H.shape[-3:]), Phi.reshape(-1, *Phi.shape[-2:])
    out = [solve_some_irl(Mf[i], Hf[i], Pf[i], constraint, eps, constant_tol, unseen_tol) for i in range(Mf.shape[0])]
    return out  # one estimate per problem, leading dimensions flattened in C order
