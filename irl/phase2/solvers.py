"""Solvers of phase 2 on the simplex ``{omega >= 0, sum omega = 1}`` (thesis §5.4.2).

* :func:`simplex_qp`: ``min ||M omega||^2`` (GIRL, plain SOME-IRL; convex QP, Clarabel called directly);
* :func:`hessian_sdp`: the same with ``lambda_max(sum_k omega_k H_k) <= -eps`` (eq. 5.6 with the soft
  threshold; an SDP, ``cvxpy`` + Clarabel, SCS as fall-back);
* the curvature heuristic (eq. 5.7) is :func:`irl.phase2.curvature.curvature_slsqp`, the Hessian
  constraint for many policy parameters :func:`irl.phase2.hessian_cuts.hessian_cuts`; both return a
  :class:`ConstrainedSolution` (the weights and how the constraint was met);
* :func:`em_slsqp`: EM-IRL's ``min (mu_hat(omega) - mu)' Sigma^-1 (mu_hat(omega) - mu)`` (eq. 5.10,
  non-convex: SLSQP from the simplex centre, as *(orig)*).

The QP goes to Clarabel in the form ``cvxpy`` would give it (variables ``[omega, t]``, ``min t't`` s.t.
``t = M omega``; on the LQR and NLS experiments' data sets the two agree to 1e-11, on the ship
sweep's exactly), without importing
``cvxpy``, whose import (``scipy.stats`` included) would be most of a short ``irl.cli`` run.  The SDPs
use ``cvxpy`` problems built once per shape with parameters (DPP) and re-solved, so a sweep pays the
compilation once.  ``M`` is divided by its Frobenius norm inside the QP (same minimiser, better
conditioning); ``H`` and the thresholds keep their units.  Every solve checks the solver status: an
infeasible constraint or a failed solve raises :class:`~irl.errors.IRLSolverError` naming the
constraint and what to relax.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from ..errors import IRLSolverError

__all__ = ["simplex_qp", "hessian_sdp", "min_lambda_max", "em_slsqp", "project_simplex", "ConstrainedSolution"]

_CACHE: dict = {}


@dataclass(frozen=True)
class ConstrainedSolution:
    """A constrained phase-2 solve: ``omega [K]`` on the simplex; ``status``, how the constraint was met
    (a short tag such as ``unconstrained``, ``slsqp``, ``segment``, ``cuts``); ``iterations``, the
    solver's iterations; ``message``, the same in words (iteration caps included)."""

    omega: np.ndarray
    status: str
    iterations: int
    message: str = ""

    def describe(self) -> str:
        """``status`` and ``message`` in one line (for a sweep's ``status`` entry)."""
        return f"{self.status}: {self.message}" if self.message else self.status
_OK = ("optimal", "optimal_inaccurate")


def project_simplex(w: np.ndarray) -> np.ndarray:
    """Clip round-off below zero and renormalise."""
    w = np.clip(np.asarray(w, dtype=np.float64), 0.0, None)
    s = w.sum()
    return w / s if s > 0 else np.full_like(w, 1.0 / w.size)


def _np(x) -> np.ndarray:
    return x.detach().cpu().numpy().astype(np.float64) if isinstance(x, torch.Tensor) else np.asarray(x, np.float64)


def _problem(kind: str, P: int, K: int, Ph: int = 0):
    """The cached cvxpy problem: ``M [P, K]``, Hessian ``[K, Ph, Ph]``."""
    key = (kind, P, K, Ph)
    if key in _CACHE:
        return _CACHE[key]
    import cvxpy as cp

    w = cp.Variable(K)
    cons = [w >= 0, cp.sum(w) == 1]
    par = {} if kind == "lmax" else {"A": cp.Parameter((P, K))}
    if kind == "sdp":
        Hf = cp.Parameter((Ph * Ph, K))
        eps = cp.Parameter(nonneg=True)
        Hw = cp.reshape(Hf @ w, (Ph, Ph), order="C")
        cons.append(cp.lambda_max(0.5 * (Hw + Hw.T)) <= -eps)
        par.update(Hf=Hf, eps=eps)
        obj = cp.Minimize(cp.sum_squares(par["A"] @ w))
    elif kind == "lmax":
        Hf = cp.Parameter((Ph * Ph, K))
        Hw = cp.reshape(Hf @ w, (Ph, Ph), order="C")
        par.update(Hf=Hf)
        obj = cp.Minimize(cp.lambda_max(0.5 * (Hw + Hw.T)))
    else:
        obj = cp.Minimize(cp.sum_squares(par["A"] @ w))
    prob = cp.Problem(obj, cons)
    _CACHE[key] = (prob, w, par)
    return _CACHE[key]


def _solve(prob, solvers=("CLARABEL", "SCS")):
    import cvxpy as cp

    last = None
    for s in solvers:
        try:
            prob.solve(solver=s)
        except cp.error.SolverError as err:   # numerical trouble: try the next solver
            last = err
            continue
        if prob.status in _OK or prob.status in ("infeasible", "infeasible_inaccurate"):
            return prob.status
    return prob.status if last is None else f"solver error ({last})"


def _normalised(M: np.ndarray) -> np.ndarray:
    n = np.linalg.norm(M)
    return M / n if n > 0 else M


def simplex_qp(M) -> np.ndarray:
    """``argmin ||M omega||^2`` on the simplex (``M [P, K]``)."""
    M = _np(M)
    P, K = M.shape
    if K == 1:
        return np.ones(1)
    if not np.isfinite(M).all():
        raise IRLSolverError("the simplex QP min ||G omega||^2 got a gradient matrix with NaN or infinite entries; "
                             "check the demonstrations (non-finite rewards or log-likelihood gradients) and the "
                             "reward features", "simplex")
    import clarabel
    from scipy import sparse

    Mn = _normalised(M)
    # x = [omega (K), t (P)]: min t't  s.t.  t - Mn omega = 0, sum omega = 1 (zero cone), omega >= 0
    Q = sparse.block_diag([sparse.csc_matrix((K, K)), 2.0 * sparse.eye(P)], format="csc")
    A = sparse.vstack([sparse.hstack([-Mn, sparse.eye(P)]),
                       sparse.hstack([np.ones((1, K)), sparse.csc_matrix((1, P))]),
                       sparse.hstack([-sparse.eye(K), sparse.csc_matrix((K, P))])], format="csc")
    b = np.r_[np.zeros(P), 1.0, np.zeros(K)]
    settings = clarabel.DefaultSettings()
    settings.verbose = False
    sol = clarabel.DefaultSolver(Q, np.zeros(K + P), A, b, [clarabel.ZeroConeT(P + 1), clarabel.NonnegativeConeT(K)],
                                 settings).solve()
    status = str(sol.status)
    x = np.asarray(sol.x)
    if status not in ("Solved", "AlmostSolved") or not np.isfinite(x).all():
        raise IRLSolverError(f"the simplex QP min ||G omega||^2 failed (Clarabel status {status}); the gradient matrix "
                             f"may hold NaN or be badly scaled: check the demonstrations and the reward features",
                             "simplex")
    return project_simplex(x[:K])


def min_lambda_max(H) -> tuple[float, np.ndarray]:
    """``min_omega lambda_max(H(omega))`` on the simplex and its minimiser (feasibility diagnostic)."""
    H = _np(H)
    K, P, _ = H.shape
    prob, w, par = _problem("lmax", 0, K, P)
    par["Hf"].value = H.reshape(K, P * P).T
    status = _solve(prob)
    if status not in _OK:
        raise IRLSolverError(f"min lambda_max(H(omega)) on the simplex failed (status {status!r})", "hessian")
    return float(prob.value), project_simplex(w.value)


def hessian_sdp(M, H, eps: float) -> np.ndarray:
    """``argmin ||M omega||^2`` on the simplex s.t. ``lambda_max(H(omega)) <= -eps`` (``H [K, P, P]``)."""
    M, H = _np(M), _np(H)
    P, K = M.shape
    Ph = H.shape[-1]
    if H.shape != (K, Ph, Ph):
        raise ValueError(f"hessian_sdp: H must be [K={K}, P, P], got {list(H.shape)}")
    if eps < 0:
        raise ValueError(f"hessian eps must be >= 0, got {eps}")
    prob, w, par = _problem("sdp", P, K, Ph)
    par["A"].value = _normalised(M)
    par["Hf"].value = H.reshape(K, Ph * Ph).T
    par["eps"].value = float(eps)
    status = _solve(prob)
    lam = None
    if status in _OK:
        omega = project_simplex(w.value)
        lam = float(np.linalg.eigvalsh(np.einsum("k,kpq->pq", omega, H)).max())
        if lam <= -eps + 1e-6 * max(1.0, abs(eps)):
            return omega
    best, at = min_lambda_max(H)
    if best <= -eps:    # feasible, but the solver's point misses the bound: numerical trouble, not infeasibility
        raise IRLSolverError(
            f"the Hessian-constrained QP (lambda_max(H(omega)) <= -{eps:g}) did not solve accurately (status "
            f"{status!r}, lambda_max at its solution {lam}); the bound is reachable (lowest lambda_max {best:.4g}): "
            f"relax it slightly (irl.hessian.eps) or rescale the reward features", "hessian", best)
    hint = (f"lower irl.hessian.eps below {-best:.3g}" if best < 0 else
            "no weights on the simplex make the Hessian negative definite with these features; add trajectories "
            "(the Hessian estimate is noisy), change the reward features, or use the curvature heuristic")
    raise IRLSolverError(
        f"the Hessian constraint lambda_max(H(omega)) <= -{eps:g} is infeasible (status {status!r}): the lowest "
        f"largest eigenvalue reachable on the simplex is {best:.4g} (at omega = {np.round(at, 4).tolist()}); "
        f"relax it: {hint}", "hessian", best)


def em_slsqp(theta, Phi, mean, precision, beta: float = 1.0, max_iter: int = 600) -> np.ndarray:
    """EM-IRL (eq. 5.8-5.11): ``argmin (mu_hat - mu)' Sigma^-1 (mu_hat - mu)`` on the simplex with
    ``mu_hat(omega) = theta' softmax(beta Phi omega)``."""
    from scipy.optimize import minimize

    theta, Phi, mean, S = _np(theta), _np(Phi), _np(mean), _np(precision)
    N, K = Phi.shape

    def f(w):
        J = beta * (Phi @ w)
        a = np.exp(J - J.max())
        a /= a.sum()
        d = theta.T @ a - mean
        Sd = S @ d
        dmu = beta * theta.T @ ((np.diag(a) - np.outer(a, a)) @ Phi)          # [P, K]
        return float(d @ Sd), 2.0 * dmu.T @ Sd

    res = minimize(f, np.full(K, 1.0 / K), jac=True, method="SLSQP", bounds=[(0.0, 1.0)] * K,
                   constraints=[{"type": "eq", "fun": lambda w: np.sum(w) - 1.0, "jac": lambda w: np.ones_like(w)}],
                   options={"maxiter": max_iter, "ftol": 1e-14})
    if not res.success and "Iteration limit" not in str(res.message):
        raise IRLSolverError(f"EM-IRL's SLSQP failed ({res.message}); the returns may be badly scaled for the "
                             f"exponential weights: lower irl.emirl.beta", "emirl")
    return project_simplex(res.x)
