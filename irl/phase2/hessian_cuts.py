"""The Hessian-constrained SOME-IRL QP for many policy parameters, by a cutting-plane method.

Same problem as :func:`~.solvers.hessian_sdp` (thesis eq. 5.6 with the soft threshold):

    min ||M omega||^2   s.t.  omega on the simplex,  lambda_max(sum_k omega_k H_k) <= -eps,

but without the semidefinite program, whose ``cvxpy`` form stores ``H`` as a ``[P^2, K]`` parameter and
builds a ``P x P`` cone: for the ship's ``P = 108`` policy parameters that is ``11664`` rows per reward
feature, too large in memory and time to be usable (docs/irl_ship.md, "SOME-IRL with 108 policy
parameters").  Here the LMI is replaced by its linear cuts: ``lambda_max(H(omega)) <= -eps``
iff ``v' H(omega) v <= -eps`` for every unit ``v``, and each cut is linear in ``omega``
(``sum_k omega_k v'H_k v``).  Kelley's method: solve the QP with the cuts found so far, take the
eigenvectors of ``H(omega)`` whose eigenvalues exceed ``-eps``, add their cuts, repeat until
``lambda_max <= -eps + tol``.  Every QP is a relaxation, so its value never decreases and the first
feasible iterate is optimal up to ``tol``; an infeasible relaxation proves the constraint infeasible.

Feasibility is settled first, by the LP ``min t s.t. v'H(omega)v <= t`` over the same kind of cuts
(:func:`min_lambda_max_cuts`): its value is a lower bound of the lowest reachable ``lambda_max`` and the
best iterate an upper bound, so the constraint is proved infeasible as soon as the lower bound passes
``-eps``.  The QPs and LPs are solved by Clarabel (the interior-point solver ``cvxpy`` itself uses,
called directly: one small problem per iteration, no re-compilation) and HiGHS (scipy).  Memory: ``H``
itself, ``O(K P^2)``.

Departure for the relaxed retry (docs/irl_ship.md): ``eps`` may be negative, i.e. a bound
``lambda_max <= |eps|`` above zero, which :func:`irl.experiments.common.solve_or_relax` uses when no
reward on the simplex makes the estimated Hessian negative definite.
"""
from __future__ import annotations

import math
import time

import numpy as np

from ..errors import IRLSolverError
from .solvers import _np, project_simplex, simplex_qp

__all__ = ["hessian_cuts", "min_lambda_max_cuts"]


def _top(Hw: np.ndarray, above: float, n: int):
    ev, V = np.linalg.eigh(0.5 * (Hw + Hw.T))
    sel = np.nonzero(ev > above)[0][::-1][:n]
    return ev, V[:, sel]


def _cut_rows(H: np.ndarray, V: np.ndarray) -> np.ndarray:
    """``[n_cuts, K]``: ``v_j' H_k v_j`` for each column ``v_j`` of ``V`` (batched matmul, BLAS)."""
    return np.einsum("pj,kpj->jk", V, np.matmul(H, V))


def _combine(H: np.ndarray, w: np.ndarray) -> np.ndarray:
    """``sum_k w_k H_k`` as one matrix-vector product."""
    K, P, _ = H.shape
    return (w @ H.reshape(K, P * P)).reshape(P, P)


def _lmax(H: np.ndarray, w: np.ndarray) -> float:
    return float(_top(_combine(H, w), np.inf, 0)[0][-1])


def min_lambda_max_cuts(H, tol: float = 1e-7, max_iter: int = 300, cuts_per_iter: int = 10,
                        time_limit: float = float("inf"), above: float | None = None, reference: float | None = None,
                        gap: float = 0.25, start=None) -> tuple[float, np.ndarray]:
    """``min_omega lambda_max(H(omega))`` on the simplex by cutting planes on the epigraph (LP, HiGHS).

    Returns ``(best, omega)``: the lowest ``lambda_max`` of the iterates (an upper bound of the minimum,
    reached at ``omega``).  It stops when ``best`` is within ``tol`` of the LP's lower bound, after
    ``time_limit`` seconds, or -- with ``above`` -- as soon as ``best <= above``, or once the lower bound
    exceeds ``above`` (no ``omega`` reaches it) and ``best`` is within ``gap * (reference - lower)`` of it, ``reference`` being
    ``lambda_max`` at some other point (the unconstrained optimum): then ``best`` is known well enough to
    relax towards.  The first iterate is ``start`` (the simplex centre by default)."""
    from scipy.optimize import linprog

    t0 = time.perf_counter()
    H = _np(H)
    K = H.shape[0]
    w = np.full(K, 1.0 / K) if start is None else project_simplex(start)
    rows, best, best_w = [], np.inf, w
    for _ in range(max_iter):
        ev, V = _top(_combine(H, w), -np.inf, cuts_per_iter)
        if ev[-1] < best:
            best, best_w = float(ev[-1]), w
        if above is not None and best <= above:
            break                                                    # a point below ``above`` exists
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
        if above is not None and lower > above:
            span = (reference if reference is not None else best) - lower
            if best - lower <= gap * max(span, 0.0):
                break
    return best, best_w


class _CutQP:
    """``min w'Qw`` on the simplex s.t. ``A w <= b`` with Clarabel (``Q`` PSD, ``[K, K]``)."""

    def __init__(self, Q: np.ndarray):
        import clarabel
        from scipy import sparse

        self._clarabel, self._sparse = clarabel, sparse
        self.K = Q.shape[0]
        self.P = sparse.triu(sparse.csc_matrix(2.0 * Q)).tocsc()
        self.base = np.vstack([np.ones((1, self.K)), -np.eye(self.K)])
        s = clarabel.DefaultSettings()
        s.verbose = False
        s.tol_gap_abs, s.tol_gap_rel = 1e-14, 1e-10          # the objective is ~1e-10 near M's null space
        self.settings = s

    def solve(self, A: np.ndarray, b: np.ndarray) -> np.ndarray | None:
        """The minimiser, or None when the cuts leave no feasible point."""
        c = self._clarabel
        K = self.K
        At = self._sparse.csc_matrix(np.vstack([self.base, A]))
        cones = [c.ZeroConeT(1), c.NonnegativeConeT(K + len(A))]
        sol = c.DefaultSolver(self.P, np.zeros(K), At, np.r_[1.0, np.zeros(K), b], cones, self.settings).solve()
        status = str(sol.status)
        if "Infeasible" in status:
            return None
        if status not in ("Solved", "AlmostSolved"):
            raise IRLSolverError(f"the Hessian-constrained QP's cutting-plane subproblem failed (Clarabel status "
                                 f"{status}); rescale the reward features", "hessian")
        return project_simplex(np.asarray(sol.x))


def hessian_cuts(M, H, eps: float, tol: float = 1e-6, max_iter: int = 200, cuts_per_iter: int = 5,
                 time_limit: float = float("inf")) -> np.ndarray:
    """``argmin ||M omega||^2`` on the simplex s.t. ``lambda_max(H(omega)) <= -eps`` (module docstring;
    ``eps < 0``: the relaxed bound ``lambda_max <= |eps|``).  Raises :class:`~irl.errors.IRLSolverError`
    (``constraint="hessian"``; ``best`` = the lowest reachable ``lambda_max`` found, ``reference`` =
    ``lambda_max`` at the unconstrained optimum) when the constraint cannot be met, or is not met within
    ``time_limit`` seconds (the feasibility LP and the cutting-plane loop each get that long)."""
    M, H = _np(M), _np(H)
    P, K = M.shape
    if H.shape[0] != K or H.shape[1] != H.shape[2]:
        raise ValueError(f"hessian_cuts: H must be [K={K}, P, P], got {list(H.shape)}")
    if not math.isfinite(eps):
        raise ValueError(f"hessian eps must be a finite number, got {eps}")
    n = np.linalg.norm(M)
    Q = (M.T @ M) / (n * n if n > 0 else 1.0)
    w = simplex_qp(M)
    ref = _lmax(H, w)
    if ref <= -eps + tol * max(1.0, abs(eps)):
        return w                                              # the unconstrained optimum already complies
    best, at = min_lambda_max_cuts(H, time_limit=time_limit, above=-eps, reference=ref, start=w)
    floor = 1e-9 * max(float(np.abs(H).max()), 1e-300)
    if abs(best) <= floor:
        best = 0.0          # numerically zero (e.g. N < P: the estimate is singular)
    if best - 1e-7 * max(1.0, abs(best)) > -eps or (0 <= eps <= floor):
        _raise_infeasible(eps, best, at, ref)
    qp, rows = _CutQP(Q), []
    t0 = time.perf_counter()
    for _ in range(max_iter):
        if time.perf_counter() - t0 > time_limit:
            break
        ev, V = _top(_combine(H, w), -eps, cuts_per_iter)
        if ev[-1] <= -eps + tol * max(1.0, abs(eps)):
            return w
        rows.append(_cut_rows(H, V))
        A = np.vstack(rows)
        x = qp.solve(A, np.full(len(A), -eps))
        if x is None or np.max(A @ x) > -eps + 1e-6 * max(1.0, abs(eps)):
            break                                             # the relaxation itself has no feasible point
        w = x
    raise IRLSolverError(
        f"the Hessian-constrained QP (lambda_max(H(omega)) <= {-eps:g}) did not converge in {max_iter} cutting-plane "
        f"iterations or {time_limit:g} s although the bound is reachable (lowest lambda_max {best:.4g}); relax it "
        f"slightly", "hessian", best, ref)


def _raise_infeasible(eps, best, at, ref):
    hint = (f"lower irl.constraints.hessian.eps below {-best:.3g}" if best < 0 else
            "no weights on the simplex make the Hessian negative definite with these features (with fewer "
            "trajectories than policy parameters the estimate is singular); add trajectories, change the reward "
            "features, use the curvature heuristic, or on_infeasible: relax")
    raise IRLSolverError(
        f"the Hessian constraint lambda_max(H(omega)) <= {-eps:g} is infeasible: the lowest largest eigenvalue "
        f"reachable on the simplex is {best:.4g} (at omega = {np.round(at, 4).tolist()[:8]}...; {ref:.4g} at the "
        f"unconstrained optimum); relax it: {hint}", "hessian", best, ref)
