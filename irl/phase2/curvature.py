"""SOME-IRL's curvature heuristic (thesis §5.4.2, eq. 5.7) with a bounded amount of work.

    min ||M omega||^2   s.t.  omega on the simplex,  c(omega) = g' H(omega) g <= K < 0,   g = M omega,

``H(omega) = sum_k omega_k H_k``: ``c`` is cubic in ``omega`` and the problem is not convex.  SLSQP
started at the unconstrained optimum ``w0`` cannot move: there ``g = 0``, so ``c`` and its gradient
vanish and the linearised constraint ``0 <= K`` is incompatible.  Restarting SLSQP from ``K + 2``
points (one per feature) costs ``K`` local solves (minutes for the ship's 200-400 tile features).

Here the start is computed instead.  On the segment from ``w0`` to the vertex ``e_k``,
``omega(t) = w0 + t (e_k - w0)``, both ``g`` and ``H`` are affine in ``t``, so ``c`` is a cubic in ``t``
whose four coefficients, for all ``K`` segments at once, cost ``O(K P^2)`` (as much as one evaluation
of ``c``'s gradient); the objective is a quadratic in ``t``.  The start is the feasible point of lowest
objective over all the segments (a dense grid of ``t`` refined by bisection at the boundary), so it
meets the constraint and ``c``'s gradient does not vanish there.  Then **one** SLSQP run (at most
``max_iter`` iterations) improves it.  The answer is the feasible SLSQP iterate of lowest objective
when it beats the start, otherwise the start itself (the *fallback*: always feasible).  Only when no segment
reaches the bound does one more SLSQP run minimise ``c`` itself, from the segments' lowest point, to
look for a feasible point off the segments (then the objective's run starts there); failing that, the
constraint is reported infeasible with the lowest curvature found (:class:`~irl.errors.IRLSolverError`
``best``, for a caller that relaxes the bound).  At most three SLSQP runs, whatever ``K``.

The returned :class:`~.solvers.ConstrainedSolution` says how the bound was met (``status``):
``unconstrained`` (``w0`` already meets it), ``slsqp`` (SLSQP improved the start), ``segment`` (the
fallback start), each with the SLSQP iterations used and whether SLSQP hit ``max_iter``.
"""
from __future__ import annotations

import numpy as np

from ..errors import IRLSolverError
from .solvers import ConstrainedSolution, _np, project_simplex, simplex_qp

__all__ = ["curvature_slsqp", "curvature", "segment_cubics"]

_GRID = 257          # points of t in [0, 1] per segment (the cubic's crossing is then refined by bisection)


def curvature(M: np.ndarray, H: np.ndarray, w: np.ndarray) -> tuple[float, np.ndarray]:
    """``c(w) = g' H(w) g`` with ``g = M w`` and its gradient ``[K]``, in one pass over ``H``:
    ``H_k g`` for every ``k`` gives both ``H(w) g = sum_k w_k H_k g`` and ``dc/dw_k = 2 m_k' H(w) g + g' H_k g``."""
    K, P, _ = H.shape
    g = M @ w
    Hkg = (H.reshape(K * P, P) @ g).reshape(K, P)              # H_k g for every k
    Hg = w @ Hkg                                               # H(w) g
    return float(g @ Hg), 2.0 * (M.T @ Hg) + Hkg @ g


class _Cached:
    """``curvature`` at the last point asked (SLSQP asks for the value and the gradient separately)."""

    def __init__(self, M, H):
        self.M, self.H, self.x, self.out = M, H, None, None

    def __call__(self, w):
        if self.x is None or not np.array_equal(w, self.x):
            self.x, self.out = np.array(w, copy=True), curvature(self.M, self.H, w)
        return self.out


def segment_cubics(M: np.ndarray, H: np.ndarray, w0: np.ndarray) -> np.ndarray:
    """``[K, 4]``: the coefficients ``(a0, a1, a2, a3)`` of ``c(w0 + t (e_k - w0)) = sum_j a_j t^j`` for
    every vertex ``e_k``.  With ``g(t) = g0 + t d_k`` (``d_k = m_k - g0``) and ``H(t) = H0 + t E_k``
    (``E_k = H_k - H0``): ``a0 = g0'H0 g0``, ``a1 = 2 d'H0 g0 + g0'E g0``, ``a2 = d'H0 d + 2 d'E g0``,
    ``a3 = d'E d``."""
    g0 = M @ w0
    K, P, _ = H.shape
    H0 = (w0 @ H.reshape(K, P * P)).reshape(P, P)
    D = M - g0[:, None]                                      # [P, K]: column k is d_k
    H0g0 = H0 @ g0
    Hg0 = (H.reshape(K * P, P) @ g0).reshape(K, P)           # H_k g0
    HD = np.matmul(H, D.T[:, :, None])[..., 0]               # H_k d_k
    H0D = H0 @ D                                             # [P, K]
    a0 = float(g0 @ H0g0)
    dH0g0 = D.T @ H0g0
    g0Eg0 = Hg0 @ g0 - a0
    dH0d = np.einsum("pk,pk->k", D, H0D)
    dEg0 = np.einsum("pk,kp->k", D, Hg0) - dH0g0
    dEd = np.einsum("pk,kp->k", D, HD) - dH0d
    return np.stack([np.full_like(dH0d, a0), 2.0 * dH0g0 + g0Eg0, dH0d + 2.0 * dEg0, dEd], axis=1)


def _poly(a: np.ndarray, t: np.ndarray) -> np.ndarray:
    return a[:, :1] + t * (a[:, 1:2] + t * (a[:, 2:3] + t * a[:, 3:4]))


def _segment_start(M, Q, H, w0, bound):
    """The feasible point of lowest objective on the ``K`` segments ``[w0, e_k]`` (None if there is none)
    and the point of lowest curvature on them, with that curvature."""
    a = segment_cubics(M, H, w0)                             # [K, 4]
    t = np.linspace(0.0, 1.0, _GRID)[None, :]                # [1, T]
    c = _poly(a, t)                                          # [K, T]
    # objective along the segment: (w0 + t d)' Q (w0 + t d), d = e_k - w0
    Qw0 = Q @ w0
    f0, f1, f2 = float(w0 @ Qw0), 2.0 * (Qw0 - float(w0 @ Qw0)), np.diag(Q) - 2.0 * Qw0 + float(w0 @ Qw0)
    f = f0 + t * (f1[:, None] + t * f2[:, None])             # [K, T]
    low = np.unravel_index(np.argmin(c), c.shape)
    lowest = (float(c[low]), _on_segment(w0, low[0], float(t[0, low[1]])))
    ok = c <= bound
    if not ok.any():
        return None, lowest
    k, j = np.unravel_index(np.argmin(np.where(ok, f, np.inf)), f.shape)
    tk = float(t[0, j])
    if j > 0 and not ok[k, j - 1]:                           # refine the crossing between t[j-1] and t[j]
        lo, hi = float(t[0, j - 1]), tk
        for _ in range(50):
            mid = 0.5 * (lo + hi)
            lo, hi = (lo, mid) if _poly(a[k:k + 1], np.array([[mid]]))[0, 0] <= bound else (mid, hi)
        tk = hi
    return _on_segment(w0, k, tk), lowest


def _on_segment(w0, k, t):
    w = (1.0 - t) * w0
    w[k] += t
    return w


def _slsqp(fun, start, cons, K, max_iter, callback=None):
    from scipy.optimize import minimize

    return minimize(fun, start, jac=True, method="SLSQP", bounds=[(0.0, None)] * K, constraints=cons,
                    options={"maxiter": max_iter, "ftol": 1e-12}, callback=callback)


class _BestFeasible:
    """SLSQP's iterates are not all feasible and its objective is not monotone along them: keep the
    feasible iterate of lowest objective (SLSQP's ``callback``)."""

    def __init__(self, obj, feasible, start):
        self.obj, self.feasible = obj, feasible
        self.w, self.f = project_simplex(start), obj(project_simplex(start))[0]

    def __call__(self, x):
        w = project_simplex(x)
        f = self.obj(w)[0]
        if f < self.f and self.feasible(w):
            self.w, self.f = w, f


def curvature_slsqp(M, H, bound: float, w0=None, max_iter: int = 200) -> ConstrainedSolution:
    """``argmin ||M omega||^2`` on the simplex s.t. ``g' H(omega) g <= bound`` (``bound < 0``; ``M [P, K]``,
    ``H [K, P, P]``): the segment start and one SLSQP run of at most ``max_iter`` iterations (module
    docstring).  ``w0``: the unconstrained optimum (computed by default).  Raises
    :class:`~irl.errors.IRLSolverError` (``constraint="curvature"``, ``best`` = the lowest curvature found)
    when no feasible point is found."""
    M, H = _np(M), _np(H)
    P, K = M.shape
    if H.shape != (K, P, P):
        raise ValueError(f"curvature_slsqp: H must be [K={K}, P, P], got {list(H.shape)}")
    if not bound < 0:
        raise ValueError(f"the curvature bound K must be negative (K = -eps), got {bound}")
    if not (isinstance(max_iter, int) and max_iter >= 1):
        raise ValueError(f"curvature_slsqp: max_iter must be a positive int, got {max_iter!r}")
    w0 = simplex_qp(M) if w0 is None else project_simplex(w0)
    if curvature(M, H, w0)[0] <= bound:
        return ConstrainedSolution(w0, "unconstrained", 0)
    Q = M.T @ M / max(np.linalg.norm(M) ** 2, 1e-300)
    obj = lambda w: (float(w @ Q @ w), 2.0 * Q @ w)  # noqa: E731
    ones = {"type": "eq", "fun": lambda w: np.sum(w) - 1.0, "jac": lambda w: np.ones_like(w)}
    cur = _Cached(M, H)
    cons = [ones, {"type": "ineq", "fun": lambda w: bound - cur(w)[0], "jac": lambda w: -cur(w)[1]}]
    feasible = lambda w: cur(w)[0] <= bound + 1e-6 * abs(bound)  # noqa: E731
    start, (lowest, at) = _segment_start(M, Q, H, w0, bound)
    iters, tag = 0, ""
    if start is None:                    # off the segments: one run that minimises the curvature itself
        res = _slsqp(cur, at, [ones], K, max_iter)
        w = project_simplex(res.x)
        iters += int(res.nit)
        lowest = min(lowest, cur(w)[0])
        if not feasible(w):
            hint = (f"move K toward 0 (lower the curvature eps below {-lowest:.3g}), add trajectories, or use the "
                    f"Hessian constraint" if lowest < 0 else "no weights found give a negative curvature along the "
                    "gradient; add trajectories, change the reward features, or use the Hessian constraint")
            raise IRLSolverError(
                f"the curvature constraint g(omega)' H(omega) g(omega) <= K = {bound:g} could not be met: the lowest "
                f"curvature found on the segments from the unconstrained optimum to the vertices and by SLSQP from "
                f"there is {lowest:.4g}; relax it: {hint}", "curvature", float(lowest))
        start, tag = w, ", start by minimising the curvature"
    keep = _BestFeasible(obj, feasible, start)
    res = _slsqp(obj, start, cons, K, max_iter, keep)
    keep(res.x)
    iters += int(res.nit)
    cap = f", iteration cap max_iter = {max_iter} reached" if res.status == 9 else ""
    if keep.f < obj(project_simplex(start))[0]:
        return ConstrainedSolution(keep.w, "slsqp", iters, f"SLSQP: {iters} iterations{tag}{cap}")
    return ConstrainedSolution(project_simplex(start), "segment", iters,
                               f"the segment start (SLSQP: {res.message}, {iters} iterations{tag}{cap})")
