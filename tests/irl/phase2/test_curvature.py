"""The bounded curvature heuristic (thesis eq. 5.7) against a closed form and a dense grid search on the
simplex (an independent solver), its segment cubics against direct evaluation, the statuses it reports
and the bound on its work (a fixed number of SLSQP runs, whatever the number of features)."""
import numpy as np
import pytest

from irl.errors import IRLSolverError
from irl.phase2.curvature import curvature, curvature_slsqp, segment_cubics


def _c(M, H, w):
    """``g' H(w) g`` written out (the reference for the module's one-pass formula)."""
    g = M @ w
    return float(g @ np.einsum("k,kpq->pq", w, H) @ g)


def _grid(M, H, bound, n=1500):
    """Dense grid search on the 2-simplex: the feasible grid point of lowest ``||M w||^2 / ||M||^2``."""
    i, j = np.meshgrid(np.arange(n + 1), np.arange(n + 1), indexing="ij")
    keep = i + j <= n
    W = np.stack([i[keep], j[keep], n - i[keep] - j[keep]], 1) / n
    G = W @ M.T
    c = np.einsum("np,npq,nq->n", G, np.einsum("nk,kpq->npq", W, H), G)
    f = (G ** 2).sum(1) / np.sum(M ** 2)
    ok = c <= bound
    return W[ok][np.argmin(f[ok])], f[ok].min()


def _random(seed):
    g = np.random.default_rng(seed)
    M = g.normal(size=(2, 3))
    A = g.normal(size=(3, 2, 2))
    return M, 0.5 * (A + A.transpose(0, 2, 1)) - np.eye(2)


def test_two_features_closed_form():
    # M = [[1, -1]]: g = w0 - w1 = x, x = 2 w0 - 1; H_0 = -2, H_1 = -1: H(w) = -(1 + w0) = -(3 + x)/2, so
    # c = -(3 + x) x^2 / 2 and ||M w||^2 / ||M||^2 = x^2 / 2.  c <= -0.4375 needs (3 + x) x^2 >= 0.875: the
    # smallest |x| is x = +0.5 (3.5 * 0.25 = 0.875; on the negative side |x| = 0.5 gives only 0.625), w = (0.75, 0.25).
    M = np.array([[1.0, -1.0]])
    H = np.array([[[-2.0]], [[-1.0]]])
    sol = curvature_slsqp(M, H, -0.4375)
    assert sol.omega.tolist() == pytest.approx([0.75, 0.25], abs=1e-6)
    assert sol.status in ("slsqp", "segment") and "iteration cap" not in sol.message
    assert _c(M, H, sol.omega) == pytest.approx(-0.4375, rel=1e-6)


@pytest.mark.parametrize("seed", [1, 4, 5])
def test_three_features_against_a_grid_search(seed):
    M, H = _random(seed)
    bound = -0.3
    w_grid, f_grid = _grid(M, H, bound)
    sol = curvature_slsqp(M, H, bound)
    f = float(np.sum((M @ sol.omega) ** 2) / np.sum(M ** 2))
    assert _c(M, H, sol.omega) <= bound * (1 - 1e-6)
    assert f <= f_grid + 1e-9                       # no worse than the best feasible grid point ...
    assert f >= f_grid * (1 - 2e-2)                 # ... and the grid (step 1/1500) is close to the optimum
    np.testing.assert_allclose(sol.omega, w_grid, atol=3e-3)


def test_segment_cubics_match_direct_evaluation():
    g = np.random.default_rng(0)
    P, K = 3, 5
    M = g.normal(size=(P, K))
    A = g.normal(size=(K, P, P))
    H = A + A.transpose(0, 2, 1)
    w0 = g.dirichlet(np.ones(K))
    a = segment_cubics(M, H, w0)
    for k in range(K):
        for t in (0.0, 0.3, 1.0):
            w = (1 - t) * w0
            w[k] += t
            assert a[k] @ t ** np.arange(4) == pytest.approx(_c(M, H, w), abs=1e-10)
    c, dc = curvature(M, H, w0)
    num = [(_c(M, H, w0 + 1e-6 * e) - _c(M, H, w0 - 1e-6 * e)) / 2e-6 for e in np.eye(K)]
    assert c == pytest.approx(_c(M, H, w0), abs=1e-12)
    np.testing.assert_allclose(dc, num, rtol=1e-6, atol=1e-8)


def test_unconstrained_optimum_kept_when_it_complies():
    # M = [[1, 0]]: the unconstrained optimum is w = (0, 1) with g = 0, c = 0; with M = [[1, 1]] g = 1 on the
    # whole simplex and H = -I gives c = -1 <= -0.5 at the unconstrained optimum (the QP's interior point)
    M = np.array([[1.0, 1.0]])
    H = np.stack([-np.eye(1), -np.eye(1)])
    sol = curvature_slsqp(M, H, -0.5)
    assert sol.status == "unconstrained" and sol.iterations == 0
    assert _c(M, H, sol.omega) == pytest.approx(-1.0)


def test_infeasible_bound_names_the_lowest_curvature():
    # H_k = I: c = ||M w||^2 >= 0 everywhere, so c <= -0.1 is infeasible; the lowest curvature is the lowest
    # ||M w||^2 on the simplex (found here on the grid)
    M, _ = _random(1)
    H = np.stack([np.eye(2)] * 3)
    w_grid, _ = _grid(M, H, np.inf)
    lowest = float(np.sum((M @ w_grid) ** 2))
    with pytest.raises(IRLSolverError, match=r"curvature constraint .* <= K = -0.1 could not be met.*relax it") as err:
        curvature_slsqp(M, H, -0.1)
    assert err.value.constraint == "curvature" and err.value.best == pytest.approx(lowest, rel=1e-4)
    with pytest.raises(ValueError, match="must be negative"):
        curvature_slsqp(M, H, 0.1)
    with pytest.raises(ValueError, match=r"H must be \[K=3, P, P\]"):
        curvature_slsqp(M, H[:2], -0.1)


def test_iteration_cap_is_reported_and_the_answer_stays_feasible():
    M, H = _random(4)
    sol = curvature_slsqp(M, H, -0.3, max_iter=1)
    assert "iteration cap max_iter = 1 reached" in sol.message and sol.iterations == 1
    assert _c(M, H, sol.omega) <= -0.3 * (1 - 1e-6)          # the segment start is feasible whatever SLSQP does


def test_work_is_bounded_whatever_the_number_of_features(monkeypatch):
    import scipy.optimize

    calls = []
    real = scipy.optimize.minimize

    def counting(*a, **k):
        calls.append(k["options"]["maxiter"])
        return real(*a, **k)
    monkeypatch.setattr(scipy.optimize, "minimize", counting)
    g = np.random.default_rng(7)
    P, K = 4, 40
    M = g.normal(size=(P, K))
    A = g.normal(size=(K, P, P))
    H = 0.5 * (A + A.transpose(0, 2, 1)) - 2.0 * np.eye(P)
    sol = curvature_slsqp(M, H, -0.05, max_iter=50)
    assert _c(M, H, sol.omega) <= -0.05 * (1 - 1e-6)
    assert len(calls) <= 2 and set(calls) == {50} and sol.iterations <= 100   # not one run per feature
