"""``simplex_qp`` (Clarabel called directly) against cvxpy's own formulation of the same QP, a second
implementation, and its input checks."""
import numpy as np
import pytest

from irl.errors import IRLSolverError
from irl.phase2.solvers import simplex_qp


def _cvxpy_qp(M):
    import cvxpy as cp

    w = cp.Variable(M.shape[1])
    cp.Problem(cp.Minimize(cp.sum_squares((M / np.linalg.norm(M)) @ w)), [w >= 0, cp.sum(w) == 1]).solve(
        solver="CLARABEL")
    return np.clip(w.value, 0, None) / np.clip(w.value, 0, None).sum()


@pytest.mark.parametrize("P,K", [(2, 2), (5, 3), (2, 6), (10, 40)])
def test_simplex_qp_equals_cvxpy(P, K):
    """Full-rank (P >= K) and degenerate (P < K: a whole face of minimisers) problems; the optimum's
    objective and, where it is unique, the point itself."""
    rng = np.random.default_rng(P * 100 + K)
    for _ in range(5):
        M = rng.normal(size=(P, K))
        w, ref = simplex_qp(M), _cvxpy_qp(M)
        assert w.shape == (K,) and (w >= 0).all() and abs(w.sum() - 1) < 1e-12
        Mn = M / np.linalg.norm(M)
        assert np.sum((Mn @ w) ** 2) <= np.sum((Mn @ ref) ** 2) + 1e-9
        if P >= K:
            np.testing.assert_allclose(w, ref, atol=1e-7)


def test_simplex_qp_known_vertex():
    """``M = [[1, 0], [0, 3]]``: ``min w1^2 + 9 w2^2`` on the simplex is at ``w = (0.9, 0.1)``."""
    np.testing.assert_allclose(simplex_qp(np.array([[1.0, 0.0], [0.0, 3.0]])), [0.9, 0.1], atol=1e-8)


def test_simplex_qp_refuses_non_finite_input():
    with pytest.raises(IRLSolverError, match="NaN or infinite"):
        simplex_qp(np.array([[1.0, np.nan], [0.0, 1.0]]))
