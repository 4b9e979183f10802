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

Both loops stop on iteration counts and tolerances only (``max_iter``, ``lp_max_iter``, ``tol``), so the
same data give the same answer on any machine.  ``time_limit`` is a safety net, not a stopping rule: a
loop that runs past it raises ``TimeoutError`` instead of returning whatever iterate it has.  A
cutting-plane loop that reaches ``max_iter`` without meeting the bound raises :class:`IterationCapError`
(an :class:`~irl.errors.IRLSolverError` that says so); a feasibility LP that reaches ``lp_max_iter``
returns its best iterate and says so in ``info["stop"]``.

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
from .solvers import ConstrainedSolution, _np, project_simplex, simplex_qp

__all__ = ["hessian_cuts", "min_lambda_max_cuts", "IterationCapError"]


class IterationCapError(IRLSolverError):
    """The cutting-plane loop reached ``max_iter`` before meeting a reachable bound (``iterations``: the cap)."""

    def __init__(self, message: str, best: float | None, reference: float | None, iterations: int):
        super().__init__(message, "hessian", best, reference)
        self.iterations = iterations


class _Deadline:
    """The safety net: ``check()`` raises ``TimeoutError`` once ``limit`` seconds have passed."""

    def __init__(self, limit: float, what: str):
        if not (isinstance(limit, (int, float)) and limit > 0):
            raise ValueError(f"hessian_cuts: time_limit must be a positive number of seconds, got {limit!r}")
        self.limit, self.what, self.t0 = float(limit), what, time.perf_counter()

    def check(self, it: int) -> None:
        if time.perf_counter() - self.t0 > self.limit:
            raise TimeoutError(f"the Hessian cutting-plane {self.what} ran past its safety time limit of {self.limit:g} s "
                               f"after {it} iterations (it stops on max_iter / tol, never on the clock): raise "
                               f"time_limit or lower max_iter")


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
                        gap: float = 0.25, start=None) -> tuple[float, np.ndarray, dict]:
    """``min_omega lambda_max(H(omega))`` on the simplex by cutting planes on the epigraph (LP, HiGHS).

    Returns ``(best, omega, info)``: the lowest ``lambda_max`` of the iterates (an upper bound of the
    minimum, reached at ``omega``) and ``info`` = ``{"iterations", "lower", "stop"}`` (the LP's lower bound
    and why it stopped: ``tol``, ``above``, ``gap``, ``lp`` or ``max_iter``).  It stops when ``best`` is
    within ``tol`` of the LP's lower bound, after ``max_iter`` iterations, or -- with ``above`` -- as soon
    as ``best <= above``, or once the lower bound
    exceeds ``above`` (no ``omega`` reaches it) and ``best`` is within ``gap * (reference - lower)`` of it, ``reference`` being
    ``lambda_max`` at some other point (the unconstrained optimum): then ``best`` is known well enough to
    relax towards.  The first iterate is ``start`` (the simplex centre by default).  ``time_limit``: the
    safety net (module docstring)."""
    from scipy.optimize import linprog

    clock = _Deadline(time_limit, "feasibility LP")
    H = _np(H)
    K = H.shape[0]
    w = np.full(K, 1.0 / K) if start is None else project_simplex(start)
    rows, best, best_w, lower, stop, it = [], np.inf, w, -np.inf, "max_iter", 0
    for it in range(1, max_iter + 1):
        clock.check(it - 1)
        ev, V = _top(_combine(H, w), -np.inf, cuts_per_iter)
        if ev[-1] < best:
            best, best_w = float(ev[-1]), w
        if above is not None and best <= above:
            stop = "above"                                           # a point below ``above`` exists
            break
        rows.append(_cut_rows(H, V))
        A = np.vstack(rows)                                          # cuts: A w - t <= 0
        res = linprog(np.r_[np.zeros(K), 1.0], A_ub=np.c_[A, -np.ones(len(A))], b_ub=np.zeros(len(A)),
                      A_eq=np.r_[np.ones(K), 0.0][None], b_eq=[1.0], bounds=[(0, None)] * K + [(None, None)],
                      method="highs")
        if res.status != 0:
            stop = "lp"
            break
        w, lower = project_simplex(res.x[:K]), float(res.x[K])
        if best - lower <= tol * max(1.0, abs(best)):
            stop = "tol"
            break
        if above is not None and lower > above:
            span = (reference if reference is not None else best) - lower
            if best - lower <= gap * max(span, 0.0):
                stop = "gap"
                break
    return best, best_w, {"iterations": it, "lower": lower, "stop": stop}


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
                 lp_max_iter: int = 300, time_limit: float = float("inf")) -> ConstrainedSolution:
    """``argmin ||M omega||^2`` on the simplex s.t. ``lambda_max(H(omega)) <= -eps`` (module docstring;
    ``eps < 0``: the relaxed bound ``lambda_max <= |eps|``).  Stops on ``tol`` or the iteration caps
    (``max_iter`` cutting-plane QPs, ``lp_max_iter`` feasibility LPs), never on the clock.  Returns a
    :class:`~.solvers.ConstrainedSolution` (``status`` ``unconstrained`` or ``cuts``, the iterations of
    both loops in ``message``).  Raises :class:`~irl.errors.IRLSolverError` (``constraint="hessian"``;
    ``best`` = the lowest reachable ``lambda_max`` found, ``reference`` = ``lambda_max`` at the
    unconstrained optimum) when the constraint cannot be met, :class:`IterationCapError` when it is
    reachable but not met in ``max_iter`` iterations, ``TimeoutError`` past ``time_limit`` seconds."""
    M, H = _np(M), _np(H)
    P, K = M.shape
    if H.shape[0] != K or H.shape[1] != H.shape[2]:
        raise ValueError(f"hessian_cuts: H must be [K={K}, P, P], got {list(H.shape)}")
    if not math.isfinite(eps):
        raise ValueError(f"hessian eps must be a finite number, got {eps}")
    for name, v in (("max_iter", max_iter), ("lp_max_iter", lp_max_iter), ("cuts_per_iter", cuts_per_iter)):
        if not (isinstance(v, int) and not isinstance(v, bool) and v >= 1):
            raise ValueError(f"hessian_cuts: {name} must be a positive int, got {v!r}")
    if not (isinstance(tol, (int, float)) and tol > 0):
        raise ValueError(f"hessian_cuts: tol must be a positive number, got {tol!r}")
    n = np.linalg.norm(M)
    Q = (M.T @ M) / (n * n if n > 0 else 1.0)
    w = simplex_qp(M)
    ref = _lmax(H, w)
    if ref <= -eps + tol * max(1.0, abs(eps)):
        return ConstrainedSolution(w, "unconstrained", 0)     # the unconstrained optimum already complies
    best, at, lp = min_lambda_max_cuts(H, max_iter=lp_max_iter, time_limit=time_limit, above=-eps, reference=ref,
                                       start=w)
    lp_note = f"feasibility LP {lp['iterations']} iterations" + (
        f" (iteration cap lp_max_iter = {lp_max_iter} reached)" if lp["stop"] == "max_iter" else f" (stop: {lp['stop']})")
    floor = 1e-9 * max(float(np.abs(H).max()), 1e-300)
    if abs(best) <= floor:
        best = 0.0          # numerically zero (e.g. N < P: the estimate is singular)
    if best - 1e-7 * max(1.0, abs(best)) > -eps or (0 <= eps <= floor):
        if lp["stop"] == "max_iter" and lp["lower"] <= -eps:
            err = IRLSolverError(                       # not proved: the LP's lower bound still allows the bound
                f"the Hessian constraint lambda_max(H(omega)) <= {-eps:g}: no point meeting it was found within the "
                f"iteration cap lp_max_iter = {lp_max_iter} of the feasibility LP (lowest lambda_max found {best:.4g}, "
                f"lower bound {lp['lower']:.4g}, so it is not proved infeasible); raise lp_max_iter", "hessian", best, ref)
            err.solver_note = lp_note
            raise err
        _raise_infeasible(eps, best, at, ref, lp_note)
    qp, rows = _CutQP(Q), []
    clock = _Deadline(time_limit, "QP loop")
    for it in range(max_iter):
        clock.check(it)
        ev, V = _top(_combine(H, w), -eps, cuts_per_iter)
        if ev[-1] <= -eps + tol * max(1.0, abs(eps)):
            return ConstrainedSolution(w, "cuts", it, f"{it} cutting-plane QPs, {lp_note}")
        rows.append(_cut_rows(H, V))
        A = np.vstack(rows)
        x = qp.solve(A, np.full(len(A), -eps))
        if x is None or np.max(A @ x) > -eps + 1e-6 * max(1.0, abs(eps)):
            raise IRLSolverError(
                f"the Hessian-constrained QP (lambda_max(H(omega)) <= {-eps:g}): the cutting-plane relaxation has no "
                f"feasible point after {it + 1} iterations although the bound looked reachable (lowest lambda_max "
                f"{best:.4g}); relax it slightly", "hessian", best, ref)
        w = x
    ev = _top(_combine(H, w), np.inf, 0)[0]
    if ev[-1] <= -eps + tol * max(1.0, abs(eps)):
        return ConstrainedSolution(w, "cuts", max_iter, f"{max_iter} cutting-plane QPs, {lp_note}")
    raise IterationCapError(
        f"the Hessian-constrained QP (lambda_max(H(omega)) <= {-eps:g}) did not converge within the iteration cap "
        f"max_iter = {max_iter} although the bound is reachable (lowest lambda_max {best:.4g}); raise max_iter or "
        f"relax the bound slightly", best, ref, max_iter)


def _raise_infeasible(eps, best, at, ref, lp_note=""):
    hint = (f"lower irl.constraints.hessian.eps below {-best:.3g}" if best < 0 else
            "no weights on the simplex make the Hessian negative definite with these features (with fewer "
            "trajectories than policy parameters the estimate is singular); add trajectories, change the reward "
            "features, use the curvature heuristic, or on_infeasible: relax")
    err = IRLSolverError(
        f"the Hessian constraint lambda_max(H(omega)) <= {-eps:g} is infeasible: the lowest largest eigenvalue "
        f"reachable on the simplex is {best:.4g} (at omega = {np.round(at, 4).tolist()[:8]}...; {ref:.4g} at the "
        f"unconstrained optimum; {lp_note}); relax it: {hint}", "hessian", best, ref)
    err.solver_note = lp_note             # how the search ended, for a caller's status line
    raise err
