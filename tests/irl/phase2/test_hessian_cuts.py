"""The cutting-plane Hessian-constrained QP against the cvxpy SDP (irl/phase2/solvers.py) and a case
solved by hand."""
import numpy as np
import pytest
import torch

from irl.errors import IRLSolverError
from irl.phase2.hessian_cuts import hessian_cuts, min_lambda_max_cuts
from irl.phase2.solvers import hessian_sdp, min_lambda_max


def test_hand_case_two_features():
    # M = [[1, -1]] -> ||M w||^2 = (w0 - w1)^2, unconstrained optimum w = (1/2, 1/2).  H_0 = diag(-1, -1),
    # H_1 = diag(1, 1): H(w) = (w1 - w0) I, lambda_max <= -0.2 needs w0 - w1 >= 0.2 -> w = (0.6, 0.4).
    M = np.array([[1.0, -1.0]])
    H = np.stack([-np.eye(2), np.eye(2)])
    w = hessian_cuts(M, H, 0.2)
    assert w.tolist() == pytest.approx([0.6, 0.4], abs=1e-5)
    best, at = min_lambda_max_cuts(H)                       # w = (1, 0): lambda_max = -1
    assert best == pytest.approx(-1.0, abs=1e-6)
    assert at.tolist() == pytest.approx([1.0, 0.0], abs=1e-6)
    with pytest.raises(IRLSolverError, match="infeasible") as err:
        hessian_cuts(M, H, 1.5)
    assert err.value.best == pytest.approx(-1.0, abs=1e-6)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_matches_the_sdp_on_random_problems(seed):
    g = np.random.default_rng(seed)
    P, K = 4, 6
    M = g.normal(size=(P, K))
    A = g.normal(size=(K, P, P))
    H = 0.5 * (A + A.transpose(0, 2, 1)) - 1.5 * np.eye(P) * g.uniform(0, 2, size=(K, 1, 1))
    best, _ = min_lambda_max(H)
    eps = 0.5 * max(-best, 0.0) + 1e-3 if best < 0 else None
    if eps is None:
        pytest.skip("random problem without a feasible Hessian constraint")
    w_sdp = hessian_sdp(M, H, eps)
    w_cut = hessian_cuts(M, H, eps)
    f = lambda w: float(np.sum((M @ w) ** 2))  # noqa: E731
    assert f(w_cut) == pytest.approx(f(w_sdp), rel=1e-4, abs=1e-7)
    assert np.linalg.eigvalsh(np.einsum("k,kpq->pq", w_cut, H)).max() <= -eps + 1e-5
    assert min_lambda_max_cuts(H)[0] == pytest.approx(best, abs=1e-5)
