"""The Hessian-constrained SOME-IRL QP for many policy parameters, by a cutting-plane method.

Same problem as :func:`~.solvers.hessian_sdp` (thesis eq. 5.6 with the soft threshold):

    min ||M omega||^2   s.t.  omega on the simplex,  lambda_max(sum_k omega_k H_k) <= -eps,

but without the semidefinite program, whose ``cvxpy`` form stores ``H`` as a ``[P^2, K]`` parameter and
builds a ``P x P`` cone: for the ship's ``P = 108`` policy parameters and ~190 active features it took
more than 4 GB and minutes.  Here the LMI is replaced by its linear cuts: ``lambda_max(H(omega)) <= -eps``
iff ``v' H(omega) v <= -eps`` for every unit ``v``, and each cut is linear in ``omega``
(``sum_k omega_k v'H_k v``).  Kelley's method: solve the QP with the cuts found so far (SLSQP), take
the eigenvectors of ``H(omega)`` whose eigenvalues exceed ``-eps``, add their cuts, repeat until
``lambda_max <= -eps + tol``.  Every QP is a relaxation, so its value never decreases and the first
feasible iterate is optimal up to ``tol``; an infeasible relaxation proves the constraint infeasible.
The lowest reachable ``lambda_max`` (for the error and for callers that relax ``eps``) is the LP
``min t s.t. v'H(omega)v <= t`` over the same kind of cuts.  Memory: ``H`` itself, ``O(K P^2)``.
"""
from __future__ import annotations

import numpy as np

from ..errors import IRLSolverError
from .solvers import _np, project_simplex, simplex_qp

__all__ = ["hessian_cuts", "min_lambda_max_cuts"]


def _top(Hw: np.ndarray, above: float, n: int):
    ev, V = np.linalg.eigh(0.5 * (Hw + Hw.T))
    sel = np.nonzero(ev > above)[0][::-1][:n]
    return ev, V[:, sel]


def _cut_rows(H: np.ndarray, V: np.ndarray) -> np.ndarray:
    """``[n_cuts, K]``: ``v_j' H_k v_j`` for each column ``v_j`` of ``V``."""
    return np.einsum("pj,kpq,qj->jk", V, H, V)


def min_lambda_max_cuts(H, tol: float = 1e-7, max_iter: int = 300, cuts_per_iter: int = 10,
                        time_limit: float = float("inf")) -> tuple[float, np.ndarray]:
    """``min_omega lambda_max(H(omega))`` on the simplex by cutting planes on the epigraph (LP, HiGHS);
    stops after ``time_limit`` seconds with the best value reached (an upper bound of the minimum)."""
    import time

    t0 = time.perf_counter()
    from scipy.optimize import linprog

    H = _np(H)
    K = H.shape[0]
    w = np.full(K, 1.0 / K)
    rows, best, best_w = [], np.inf, w
    for _ in range(max_iter):
        ev, V = _top(np.einsum("k,kpq->pq", w, H), -np.inf, cuts_per_iter)
        if ev[-1] < best:
            best, best_w = float(ev[-1]), w
        rows.append(_cut_rows(H, V))
        A = np.vstack(rows)                                          # cuts: A w - t <= 0
        res = linprog(np.r_[np.zeros(K), 1.0], A_ub=np.c_[A, -np.ones(len(A))], b_ub=np.zeros(len(A)),
                      A_eq=np.r_[np.ones(K), 0.0][None], b_eq=[1.0], bounds=[(0, None)] * K + [(None, None)],
                      method="highs")
        if res.status != 0:
            break
        w, lower = project_simplex(res.x[:K]), float(res.x[K])
        if best - lower <= tol * max(1.0, abs(best)) or time.perf_counter() - t0 > time_limit:
            break
    return best, best_w


def hessian_cuts(M, H, eps: float, tol: float = 1e-6, max_iter: int = 200, cuts_per_iter: int = 5,
                 time_limit: float = float("inf")) -> np.ndarray:
    """``argmin ||M omega||^2`` on the simplex s.t. ``lambda_max(H(omega)) <= -eps`` (module docstring).
    Raises :class:`~irl.errors.IRLSolverError` (``constraint="hessian"``, ``best`` = the lowest reachable
    ``lambda_max``) when the constraint cannot be met, or is not met within ``time_limit`` seconds (the
    feasibility LP and the cutting-plane loop each get that long)."""
    import time

    from scipy.optimize import minimize

    M, H = _np(M), _np(H)
    P, K = M.shape
    if H.shape[0] != K or H.shape[1] != H.shape[2]:
        raise ValueError(f"hessian_cuts: H must be [K={K}, P, P], got {list(H.shape)}")
    if eps < 0:
        raise ValueError(f"hessian eps must be >= 0, got {eps}")
    n = np.linalg.norm(M)
    Q = (M.T @ M) / (n * n if n > 0 else 1.0)
    w = simplex_qp(M)
    ev = np.linalg.eigvalsh(np.einsum("k,kpq->pq", w, H))
    if ev[-1] <= -eps + tol * max(1.0, eps):
        return w                                              # the unconstrained optimum already complies
    # feasibility first (an LP, cheap): the cutting-plane QPs approach an infeasible bound only slowly
    best, at = min_lambda_max_cuts(H, time_limit=time_limit)
    floor = 1e-9 * max(float(np.abs(H).max()), 1e-300)
    if abs(best) <= floor:
        best = 0.0          # numerically zero (e.g. N < P: the estimate is singular); nothing to relax to
    if best - 1e-7 * max(1.0, abs(best)) > -eps or eps <= floor:
        _raise_infeasible(eps, best, at)
    rows = []
    t0 = time.perf_counter()
    for _ in range(max_iter):
        if time.perf_counter() - t0 > time_limit:
            break
        ev, V = _top(np.einsum("k,kpq->pq", w, H), -eps, cuts_per_iter)
        if ev[-1] <= -eps + tol * max(1.0, eps):
            return w
        rows.append(_cut_rows(H, V))
        A = np.vstack(rows)
        cons = [{"type": "eq", "fun": lambda x: np.sum(x) - 1.0, "jac": lambda x: np.ones_like(x)},
                {"type": "ineq", "fun": lambda x, A=A: -eps - A @ x, "jac": lambda x, A=A: -A}]
        res = minimize(lambda x: (float(x @ Q @ x), 2.0 * Q @ x), w, jac=True, method="SLSQP",
                       bounds=[(0.0, 1.0)] * K, constraints=cons, options={"maxiter": 500, "ftol": 1e-14})
        x = project_simplex(res.x)
        if np.max(A @ x) > -eps + 1e-6 * max(1.0, eps):       # the relaxation itself has no feasible point
            break
        w = x
    raise IRLSolverError(
        f"the Hessian-constrained QP (lambda_max(H(omega)) <= -{eps:g}) did not converge in {max_iter} cutting-plane "
        f"iterations or {time_limit:g} s although the bound is reachable (lowest lambda_max {best:.4g}); relax it slightly", "hessian", best)


def _raise_infeasible(eps, best, at):
    hint = (f"lower irl.constraints.hessian.eps below {-best:.3g}" if best < 0 else
            "no weights on the simplex make the Hessian negative definite with these features (with fewer "
            "trajectories than policy parameters the estimate is singular); add trajectories, change the reward "
            "features, or use the curvature heuristic")
    raise IRLSolverError(
        f"the Hessian constraint lambda_max(H(omega)) <= -{eps:g} is infeasible: the lowest largest eigenvalue "
        f"reachable on the simplex is {best:.4g} (at omega = {np.round(at, 4).tolist()[:8]}...); relax it: {hint}",
        "hessian", best)
