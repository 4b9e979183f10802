"""MAP by block coordinate ascent (thesis Algorithm 2): its fixed point satisfies the three closed-form
block updates, the log posterior never decreases, and the estimate moves toward the prior as data
shrink and toward the MLE as data grow."""
import math

import torch

from irl import Demonstrations, DiagonalGainModel
from irl.phase1 import NormalWishartPrior, fit_gaussian, map_params, mle_params, normal_equations


def _data(N, T, std, seed=0, dim=2):
    """Stochastic diagonal-gain experts on random states (no dynamics needed for phase 1)."""
    g = torch.Generator().manual_seed(seed)
    theta = torch.tensor([-0.5, -0.7], dtype=torch.float64) + 0.1 * torch.randn(N, dim, generator=g, dtype=torch.float64)
    x = torch.randn(N, T, dim, generator=g, dtype=torch.float64)
    u = theta.unsqueeze(1) * x + std * torch.randn(N, T, dim, generator=g, dtype=torch.float64)
    return Demonstrations(x, u, x), theta


def test_fixed_point_and_monotone_posterior():
    d, _ = _data(30, 6, 0.3)
    prior = NormalWishartPrior(mean=0.2, kappa=2.0, dof=5.0, cov=0.05)
    r = map_params(DiagonalGainModel(2), d, 0.3, prior, tol=1e-14, max_iter=500)
    lp = torch.stack(r.log_posterior)
    assert bool((lp[1:] - lp[:-1] >= -1e-9 * lp.abs()[1:]).all())
    A, b, _ = normal_equations(DiagonalGainModel(2), d, 0.3)
    prec = torch.linalg.inv(r.cov)
    theta = torch.linalg.solve(A + prec, b + prec @ r.mean)
    torch.testing.assert_close(r.theta, theta, rtol=0, atol=1e-7)   # stopped on the posterior (tol 1e-14)
    mu0 = torch.full((2,), 0.2, dtype=torch.float64)
    torch.testing.assert_close(r.mean, (2.0 * mu0 + r.theta.sum(0)) / (2.0 + 30), rtol=0, atol=1e-10)
    z, dm = r.theta - r.mean, (r.mean - mu0).unsqueeze(-1)
    cov = ((5.0 - 2) * 0.05 * torch.eye(2, dtype=torch.float64) + z.T @ z + 2.0 * dm @ dm.T) / (30 + 5.0 - 2)
    torch.testing.assert_close(r.cov, cov, rtol=0, atol=1e-10)


def test_toward_the_mle_as_data_grow_and_toward_the_prior_as_they_shrink():
    model = DiagonalGainModel(2)
    prior = NormalWishartPrior(mean=0.0, kappa=1.0, cov=0.01)
    gap_mle, spread = [], []
    for T in (2, 5, 20, 100, 1000):          # steps per trajectory: the data of each theta_i
        d, _ = _data(20, T, 0.5, seed=3)
        r = map_params(model, d, 0.5, prior)
        mle = mle_params(model, d, 0.5)
        gap_mle.append(float((r.theta - mle).norm(dim=-1).mean()))
        # spread of the MAP estimates around their mean, relative to the MLE's: the shrinkage toward the prior
        spread.append(float((r.theta - r.mean).norm(dim=-1).mean() / (mle - mle.mean(0)).norm(dim=-1).mean()))
    assert all(a > b for a, b in zip(gap_mle, gap_mle[1:])), gap_mle
    assert gap_mle[-1] < 0.01 * gap_mle[0]
    assert all(a < b for a, b in zip(spread, spread[1:])), spread
    assert spread[0] < 0.1 and abs(spread[-1] - 1) < 0.02
    # fewer trajectories: the estimated mean moves to the prior's mean
    dist = []
    for N in (1, 3, 10, 100):
        d, _ = _data(N, 10, 0.5, seed=4)
        dist.append(float(map_params(model, d, 0.5, NormalWishartPrior(mean=0.0, kappa=5.0, cov=0.01)).mean.norm()))
    assert all(a < b for a, b in zip(dist, dist[1:])), dist


def test_map_works_where_the_mle_cannot_and_batches():
    d, theta = _data(8, 1, 0.1)              # one step per trajectory: x1 u1 and x2 u2 only... P = 2, rank 2
    x = d.observation.clone()
    x[:, :, 1] = 0.0                          # the second gain is never excited
    d = Demonstrations(x, d.action, x)
    r = map_params(DiagonalGainModel(2), d, 0.1, NormalWishartPrior(mean=-0.7, kappa=1.0, cov=0.01))
    assert bool(torch.isfinite(r.theta).all())
    torch.testing.assert_close(r.theta[:, 1], r.mean[1].expand(8), rtol=0, atol=1e-12)   # prior/pooled only
    # leading batch dimensions are independent problems
    d2, _ = _data(12, 4, 0.2, seed=5)
    both = Demonstrations(torch.stack([d2.observation, 2 * d2.observation]), torch.stack([d2.action, d2.action]),
                          torch.stack([d2.observation, d2.observation]))
    rb = map_params(DiagonalGainModel(2), both, 0.2)
    r1 = map_params(DiagonalGainModel(2), Demonstrations(2 * d2.observation, d2.action, d2.observation), 0.2)
    torch.testing.assert_close(rb.theta[1], r1.theta, rtol=1e-6, atol=1e-9)
    assert math.isfinite(float(fit_gaussian(rb.theta[0])[1].sum()))


def _neg_log_posterior_1d(X, U, s, mu0, kappa, nu0, c0):
    """Minus eq. 5.1 in 1-D written from the densities: Gaussian actions, theta_i ~ N(mu, 1/lam),
    mu ~ N(mu0, 1/(kappa lam)), lam ~ Gamma(nu0/2, rate (nu0 - 1) c0 / 2) (the 1-D Wishart with
    W0^-1 = (nu0 - P) c0); variables (theta_1..N, mu, log lam)."""
    import numpy as np

    N = X.shape[0]

    def neg(v):
        th, mu, lam = v[:N], v[N], np.exp(v[N + 1])
        lik = -0.5 * (((U - th[:, None] * X) / s) ** 2).sum()
        lp_th = 0.5 * N * np.log(lam) - 0.5 * lam * ((th - mu) ** 2).sum()
        lp_mu = 0.5 * np.log(lam) - 0.5 * kappa * lam * (mu - mu0) ** 2
        lp_lam = (nu0 / 2 - 1) * np.log(lam) - 0.5 * (nu0 - 1) * c0 * lam
        return -(lik + lp_th + lp_mu + lp_lam)

    return neg


def test_one_dimensional_mode_matches_a_generic_optimiser():
    """1-D hand case: BFGS on the log posterior written from the densities and Algorithm 2's block
    coordinate ascent reach the same mode."""
    import numpy as np
    from scipy.optimize import minimize

    x = torch.tensor([[1.0, 0.5, 0.2], [0.3, 0.2, 0.1], [2.0, -1.0, 0.5]], dtype=torch.float64).unsqueeze(-1)
    u = torch.tensor([[-0.6, -0.2, -0.15], [-0.1, -0.12, 0.0], [-1.1, 0.4, -0.3]], dtype=torch.float64).unsqueeze(-1)
    s, mu0, kappa, nu0, c0 = 0.3, -0.2, 2.0, 4.0, 0.05
    r = map_params(DiagonalGainModel(1), Demonstrations(x, u, x), s, NormalWishartPrior(mu0, kappa, nu0, c0),
                   max_iter=5000, tol=1e-15)
    X, U = x[..., 0].numpy(), u[..., 0].numpy()
    best = minimize(_neg_log_posterior_1d(X, U, s, mu0, kappa, nu0, c0), np.zeros(5), method="BFGS",
                    options={"gtol": 1e-11})
    np.testing.assert_allclose(r.theta[:, 0].numpy(), best.x[:3], rtol=0, atol=1e-6)
    assert abs(float(r.mean[0]) - best.x[3]) < 1e-6
    assert abs(float(r.cov[0, 0]) - np.exp(-best.x[4])) < 1e-6 * np.exp(-best.x[4]) + 1e-9
    mle = (X * U).sum(1) / (X * X).sum(1)                 # the case is not vacuous: the prior shrinks each theta_i
    assert np.abs(r.theta[:, 0].numpy() - mle).min() > 0.05


def test_converges_where_the_prior_outweighs_each_trajectory():
    """Weak trajectories (A_i = sum x^2 / s^2 ~ 4 against a prior precision ~1e3, the data far from the
    prior mean): alternating theta_i and mu steps close only a fraction ~A_i / Lambda of the gap per
    iteration (thousands of iterations), the joint (theta, mu) step of map_params converges in a few,
    at the mode that BFGS finds on the log posterior written from the densities."""
    import numpy as np
    from scipy.optimize import minimize

    g = torch.Generator().manual_seed(7)
    N = 12
    x = 0.3 * (1 + torch.rand(N, 3, 1, generator=g, dtype=torch.float64))
    u = -0.6 * x + 0.3 * torch.randn(N, 3, 1, generator=g, dtype=torch.float64)
    s, mu0, kappa, nu0, c0 = 0.3, 0.5, 1e-3, 3.0, 1e-3
    r = map_params(DiagonalGainModel(1), Demonstrations(x, u, x), s, NormalWishartPrior(mu0, kappa, nu0, c0),
                   max_iter=100, tol=1e-14)
    assert r.converged and r.n_iter < 60, r.n_iter
    X, U = x[..., 0].numpy(), u[..., 0].numpy()
    best = minimize(_neg_log_posterior_1d(X, U, s, mu0, kappa, nu0, c0), np.zeros(N + 2), method="BFGS",
                    options={"gtol": 1e-10})
    np.testing.assert_allclose(r.theta[:, 0].numpy(), best.x[:N], rtol=0, atol=1e-5)
    assert abs(float(r.mean[0]) - best.x[N]) < 1e-5
    assert abs(np.log(float(r.cov[0, 0])) + best.x[N + 1]) < 1e-4
    assert abs(float(r.mean[0]) - mu0) > 0.05             # not vacuous: the mode is away from the start
