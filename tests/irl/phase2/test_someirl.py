"""SOME-IRL phase 2 on data where omega* is known exactly: G omega* = 0 and the QP returns omega*; the
Hessian SDP keeps it when the threshold is reachable and names the constraint when not; the
curvature heuristic meets its bound."""
import numpy as np
import pytest
import torch

from irl import IRLSolverError
from irl.phase2 import solve_some_irl, some_irl, some_irl_terms
from irl.phase2.solvers import hessian_sdp, min_lambda_max, project_simplex, simplex_qp

OMEGA = torch.tensor([0.2, 0.5, 0.3], dtype=torch.float64)
C = torch.tensor([[1.0, 0.0], [0.0, 2.0], [-1.0, -1.0]], dtype=torch.float64)


def realisable(n=400, seed=0, extra_constant=False):
    """J_k(theta) = -||theta - c_k||^2, experts around mu = sum_k omega*_k c_k (the maximiser of
    J_omega*), antithetic draws: the empirical gradient at omega* vanishes exactly."""
    g = torch.Generator().manual_seed(seed)
    mu = OMEGA @ C
    d = 0.3 * torch.randn(n, 2, generator=g, dtype=torch.float64)
    theta = torch.cat([mu + d, mu - d])
    Phi = -((theta.unsqueeze(1) - C) ** 2).sum(-1)
    if extra_constant:
        Phi = torch.cat([Phi, torch.full((2 * n, 1), 7.0, dtype=torch.float64)], 1)
    return theta, Phi, mu, 0.09 * torch.eye(2, dtype=torch.float64)


@pytest.mark.parametrize("baseline", ["optimal", "component", "none"])
def test_gradient_vanishes_at_omega_star_and_the_qp_returns_it(baseline):
    theta, Phi, mu, cov = realisable()
    M, _ = some_irl_terms(theta, Phi, mu, cov, baseline)
    assert float((M @ OMEGA).norm()) < 1e-12 * float(M.norm())
    est = some_irl(theta, Phi, mu, cov, baseline=baseline)
    torch.testing.assert_close(est.omega, OMEGA, rtol=0, atol=1e-6)
    assert abs(float(est.omega.sum()) - 1) < 1e-12 and bool((est.omega >= 0).all())


def test_constant_feature_is_dropped_and_gets_zero_weight():
    theta, Phi, mu, cov = realisable(extra_constant=True)
    est = some_irl(theta, Phi, mu, cov)
    assert est.active.constant == [3] and float(est.omega[3]) == 0.0
    torch.testing.assert_close(est.omega[:3], OMEGA, rtol=0, atol=1e-6)


def test_hessian_sdp_keeps_omega_star_or_names_the_constraint():
    theta, Phi, mu, cov = realisable()
    est = some_irl(theta, Phi, mu, cov, constraint="hessian", eps=0.5)      # true Hessian: -2 I for any omega
    torch.testing.assert_close(est.omega, OMEGA, rtol=0, atol=1e-5)
    assert max(est.hessian_eigenvalues) < -0.5
    M, H = some_irl_terms(theta, Phi, mu, cov, hessian=True)
    best, _ = min_lambda_max(H)
    with pytest.raises(IRLSolverError, match=r"Hessian constraint lambda_max\(H\(omega\)\) <= -50 is infeasible.*"
                                             r"lower irl.hessian.eps below") as err:
        solve_some_irl(M, H, Phi, "hessian", eps=50.0)
    assert err.value.constraint == "hessian" and err.value.best == pytest.approx(best, rel=1e-5)


def test_curvature_heuristic_meets_its_bound_or_names_it():
    theta, Phi, mu, cov = realisable()
    est = some_irl(theta, Phi, mu, cov, constraint="curvature", eps=0.025)
    assert est.curvature <= -0.025 * (1 - 1e-6)                  # g = 0 at omega*: the bound moves it away
    assert est.grad_norm > 0 and abs(float(est.omega.sum()) - 1) < 1e-9
    M, H = some_irl_terms(theta, Phi, mu, cov, hessian=True)
    with pytest.raises(IRLSolverError, match=r"curvature constraint .* <= K = -1e\+09 could not be met.*relax it"):
        solve_some_irl(M, H, Phi, "curvature", eps=1e9)


def test_qp_and_sdp_against_brute_force_on_two_features():
    g = torch.Generator().manual_seed(3)
    M = torch.randn(3, 2, generator=g, dtype=torch.float64).numpy()
    b, d = M[:, 1], M[:, 0] - M[:, 1]
    a = float(np.clip(-(b @ d) / (d @ d), 0, 1))
    np.testing.assert_allclose(simplex_qp(M), [a, 1 - a], atol=1e-7)
    H = np.stack([np.diag([-1.0, 0.5]), np.diag([0.4, -2.0])])
    grid = np.linspace(0, 1, 200001)
    lam = np.maximum(-grid + 0.4 * (1 - grid), 0.5 * grid - 2.0 * (1 - grid))     # lambda_max(a H0 + (1-a) H1)
    obj = ((b[None] + grid[:, None] * d[None]) ** 2).sum(-1)
    ok = lam <= -0.2
    a_sdp = grid[ok][obj[ok].argmin()]
    np.testing.assert_allclose(hessian_sdp(M, H, 0.2), [a_sdp, 1 - a_sdp], atol=1e-4)
    np.testing.assert_allclose(project_simplex([-1e-12, 0.5, 0.5]), [0, 0.5, 0.5])
