"""The cutting-plane Hessian-constrained QP against the cvxpy SDP (irl/phase2/solvers.py) and cases
solved by hand; its answer does not depend on the clock (a jumping ``time.perf_counter``), the time
limit only raises, and the iteration caps are reported."""
import time

import numpy as np
import pytest
import torch

from irl.errors import IRLSolverError
from irl.phase2.hessian_cuts import IterationCapError, hessian_cuts, min_lambda_max_cuts
from irl.phase2.solvers import hessian_sdp, min_lambda_max


def test_hand_case_two_features():
    # M = [[1, -1]] -> ||M w||^2 = (w0 - w1)^2, unconstrained optimum w = (1/2, 1/2).  H_0 = diag(-1, -1),
    # H_1 = diag(1, 1): H(w) = (w1 - w0) I, lambda_max <= -0.2 needs w0 - w1 >= 0.2 -> w = (0.6, 0.4).
    M = np.array([[1.0, -1.0]])
    H = np.stack([-np.eye(2), np.eye(2)])
    sol = hessian_cuts(M, H, 0.2)
    assert sol.omega.tolist() == pytest.approx([0.6, 0.4], abs=1e-5)
    assert sol.status == "cuts" and sol.iterations >= 1 and "cutting-plane QPs" in sol.message
    best, at, info = min_lambda_max_cuts(H)                      # w = (1, 0): lambda_max = -1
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
    w_cut = hessian_cuts(M, H, eps).omega
    f = lambda w: float(np.sum((M @ w) ** 2))  # noqa: E731
    assert f(w_cut) == pytest.approx(f(w_sdp), rel=1e-4, abs=1e-7)
    assert np.linalg.eigvalsh(np.einsum("k,kpq->pq", w_cut, H)).max() <= -eps + 1e-5
    assert min_lambda_max_cuts(H)[0] == pytest.approx(best, abs=1e-5)
    assert min_lambda_max_cuts(H)[2]["stop"] == "tol"


def _two_feature_offset_case():
    # H(w) = diag(w0 - w1, w1 - w0) + 0.1 I: lambda_max = |w0 - w1| + 0.1 >= 0.1 everywhere (no reward makes it
    # negative definite), lowest 0.1 at w = (1/2, 1/2).  M = [[1, 0]]: ||M w||^2 = w0^2, unconstrained optimum
    # w = (0, 1) with lambda_max 1.1.
    M = np.array([[1.0, 0.0]])
    H = np.stack([np.diag([1.0, -1.0]), np.diag([-1.0, 1.0])]) + 0.1 * np.eye(2)
    return M, H


def test_infeasible_error_carries_lowest_and_reference():
    M, H = _two_feature_offset_case()
    with pytest.raises(IRLSolverError, match="infeasible") as err:
        hessian_cuts(M, H, 0.05)
    assert err.value.best == pytest.approx(0.1, abs=1e-6)
    assert err.value.reference == pytest.approx(1.1, abs=1e-3)     # the QP solver's interior optimum


def test_relaxed_positive_bound_by_hand():
    # solve_or_relax: bound = ref + f (best - ref) = 1.1 + 0.5 (0.1 - 1.1) = 0.6, i.e. |w0 - w1| <= 0.5, and
    # min w0^2 there is w0 = 0.25: w = (0.25, 0.75).
    from irl.experiments.common import solve_or_relax

    M, H = _two_feature_offset_case()
    w, used, status = solve_or_relax(lambda e: hessian_cuts(M, H, e).omega, 0.05, "relax", 0.5)
    assert status == "relaxed"
    assert used == pytest.approx(-0.6, abs=1e-3)
    assert w.tolist() == pytest.approx([0.25, 0.75], abs=1e-3)
    assert abs(w[0] - w[1]) + 0.1 <= -used + 1e-6
    assert solve_or_relax(lambda e: hessian_cuts(M, H, e).omega, 0.05, "skip", 0.5) == (None, None, "failed")


@pytest.mark.parametrize("seed", [3, 4])
def test_positive_bound_matches_a_cvxpy_sdp(seed):
    # a random problem whose constraint lambda_max <= b > 0 is active, against cvxpy's lambda_max atom
    import cvxpy as cp

    g = np.random.default_rng(seed)
    P, K = 4, 6
    M = g.normal(size=(P, K))
    A = g.normal(size=(K, P, P))
    H = 0.5 * (A + A.transpose(0, 2, 1))
    best, _ = min_lambda_max(H)
    ref = np.linalg.eigvalsh(np.einsum("k,kpq->pq", hessian_cuts(M, H, -1e6).omega, H)).max()
    b = 0.5 * (max(best, 0.0) + ref) + 0.05
    assert best < b < ref                                   # the bound is reachable and binds
    w = cp.Variable(K)
    Hw = sum(w[k] * H[k] for k in range(K))
    prob = cp.Problem(cp.Minimize(cp.sum_squares(M @ w)), [w >= 0, cp.sum(w) == 1, cp.lambda_max(Hw) <= b])
    prob.solve(solver="CLARABEL")
    w_cut = hessian_cuts(M, H, -b).omega
    assert float(np.sum((M @ w_cut) ** 2)) == pytest.approx(prob.value, rel=1e-4, abs=1e-7)
    assert np.linalg.eigvalsh(np.einsum("k,kpq->pq", w_cut, H)).max() <= b + 1e-5


def _random_problem(seed=0, P=6, K=8):
    g = np.random.default_rng(seed)
    M = g.normal(size=(P, K))
    A = g.normal(size=(K, P, P))
    H = 0.5 * (A + A.transpose(0, 2, 1)) - 2.0 * np.eye(P) * g.uniform(0, 2, size=(K, 1, 1))
    best, _ = min_lambda_max(H)
    assert best < -0.2                                           # a reachable bound, for the cases below
    return M, H, 0.5 * -best


def _jumping_clock(monkeypatch, step):
    """``time.perf_counter`` that moves ``step`` seconds per call: a machine ``step / (real time)`` slower."""
    now = [0.0]

    def clock():
        now[0] += step
        return now[0]
    monkeypatch.setattr(time, "perf_counter", clock)


def test_answer_does_not_depend_on_the_clock(monkeypatch):
    M, H, eps = _random_problem()
    hessian_cuts(M, H, eps)                 # cvxpy's first solve of a shape compiles it (last digits differ)
    ref = hessian_cuts(M, H, eps, time_limit=1e9)
    assert ref.status == "cuts" and ref.iterations >= 2                  # a problem that needs several cuts
    _jumping_clock(monkeypatch, 1000.0)                                  # each clock read: 1000 s later
    slow = hessian_cuts(M, H, eps, time_limit=1e9)
    assert np.array_equal(slow.omega, ref.omega) and slow.iterations == ref.iterations
    assert slow.message == ref.message


def test_time_limit_is_a_safety_net_that_raises(monkeypatch):
    M, H, eps = _random_problem()
    _jumping_clock(monkeypatch, 100.0)
    with pytest.raises(TimeoutError, match=r"safety time limit of 30 s .*raise time_limit or lower max_iter"):
        hessian_cuts(M, H, eps, time_limit=30.0)
    with pytest.raises(ValueError, match="time_limit must be a positive number"):
        hessian_cuts(M, H, eps, time_limit=0.0)


def test_iteration_caps_are_reported():
    M, H, eps = _random_problem()
    full = hessian_cuts(M, H, eps)
    with pytest.raises(IterationCapError, match=r"iteration cap max_iter = 1 .*raise max_iter") as err:
        hessian_cuts(M, H, eps, max_iter=1)
    assert err.value.iterations == 1 and err.value.constraint == "hessian" and err.value.best <= -eps
    assert full.status == "cuts" and "iteration cap" not in full.message
    # one LP iteration (from the unconstrained optimum) finds no point below the bound: the error says that the
    # LP's cap, not a proof, ended the search
    with pytest.raises(IRLSolverError, match=r"iteration cap lp_max_iter = 1 .*not proved infeasible.*raise lp_max_iter"):
        hessian_cuts(M, H, eps, lp_max_iter=1)
    best, at, info = min_lambda_max_cuts(H, max_iter=2)
    assert info == {"iterations": 2, "lower": info["lower"], "stop": "max_iter"} and info["lower"] <= best
    with pytest.raises(ValueError, match="max_iter must be a positive int"):
        hessian_cuts(M, H, eps, max_iter=0)
