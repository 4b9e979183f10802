"""PGPE, RWR and REPS updates against hand-written formulas, on hand-built one-decision episodes."""
import math

import pytest
import torch

from hcgl_torchrl.learners import PGPE, REPS, RWR, AdaptiveStep
from hcgl_torchrl.policies import CholeskyGaussianDistribution, DiagonalGaussianDistribution

R, N, P = 2, 8, 3


def _samples(seed=0, n=N):
    g = torch.Generator().manual_seed(seed)
    theta = torch.randn(R, n, P, generator=g, dtype=torch.float64)
    J = -(theta ** 2).sum(-1) * 10 + torch.randn(R, n, generator=g, dtype=torch.float64)
    return theta, J


@pytest.mark.parametrize("cholesky", [False, True])
def test_rwr_update_is_the_weighted_mle(bandit, cholesky):
    theta, J = _samples()
    beta = 0.3
    if cholesky:
        dist = CholeskyGaussianDistribution(torch.zeros(P), torch.eye(P), n_runs=R)
    else:
        dist = DiagonalGaussianDistribution(torch.zeros(P), 1.0, n_runs=R)
    stats = RWR(dist, n_episodes=N, beta=beta).observe(bandit(theta, J))
    assert stats["updated"].all()
    for r in range(R):
        d = [math.exp(beta * (float(J[r, i]) - float(J[r].max()))) for i in range(N)]
        s = sum(d)
        mu = sum(d[i] * theta[r, i] for i in range(N)) / s
        cov = sum(d[i] * torch.outer(theta[r, i] - mu, theta[r, i] - mu) for i in range(N)) / s
        torch.testing.assert_close(dist.mean()[r], mu)
        if cholesky:
            torch.testing.assert_close(dist.cov()[r], cov)
        else:
            torch.testing.assert_close(dist.std()[r], torch.diagonal(cov).sqrt())


def test_pgpe_update_by_hand(bandit):
    theta, J = _samples(1)
    mu0, s0 = torch.tensor([0.1, -0.2, 0.3], dtype=torch.float64), torch.tensor([1.0, 0.5, 2.0], dtype=torch.float64)
    dist = DiagonalGaussianDistribution(mu0, s0, n_runs=R)
    stats = PGPE(dist, n_episodes=N, step=AdaptiveStep(0.04)).observe(bandit(theta, J))
    for r in range(R):
        z = theta[r] - mu0
        score = torch.cat([z / s0 ** 2, -1 / s0 + z ** 2 / s0 ** 3], -1)       # [N, 2P]
        b = (score ** 2 * J[r, :, None]).sum(0) / (score ** 2).sum(0)
        g = (score * (J[r, :, None] - b)).mean(0)
        new = torch.cat([mu0, s0]) + math.sqrt(0.04 / float(g @ g)) * g
        torch.testing.assert_close(dist.get_params()[r], new)
        assert stats["grad_norm"][r].item() == pytest.approx(float(g.norm()))


def test_pgpe_parameter_no_episode_moved_gets_no_gradient(bandit):
    """Every episode draws theta_0 = mu_0: its mean score is 0 in all episodes, so its baseline is
    0 / 0, taken as 0, and its gradient component is exactly 0 (no NaN); the others as by hand."""
    theta, J = _samples(2)
    mu0, s0 = torch.tensor([0.1, -0.2, 0.3], dtype=torch.float64), torch.tensor([1.0, 0.5, 2.0], dtype=torch.float64)
    theta[..., 0] = mu0[0]
    learner = PGPE(DiagonalGaussianDistribution(mu0, s0, n_runs=R), n_episodes=N, step=0.1)
    g = learner.estimate(learner.ingest(bandit(theta, J)))
    for r in range(R):
        z = theta[r] - mu0
        score = torch.cat([z / s0 ** 2, -1 / s0 + z ** 2 / s0 ** 3], -1)       # [N, 2P], column 0 all zero
        num, den = (score ** 2 * J[r, :, None]).sum(0), (score ** 2).sum(0)
        b = torch.cat([torch.zeros(1, dtype=torch.float64), num[1:] / den[1:]])
        assert float(den[0]) == 0.0 and float(g[r, 0]) == 0.0
        torch.testing.assert_close(g[r], (score * (J[r, :, None] - b)).mean(0))


@pytest.mark.parametrize("outliers", [False, True])
def test_reps_respects_the_kl_bound(bandit, outliers):
    n, eps = 4000, 0.5
    mu0, s0 = torch.tensor([1.0, -1.0, 0.5], dtype=torch.float64), torch.tensor([0.5, 0.8, 0.3], dtype=torch.float64)
    dist = DiagonalGaussianDistribution(mu0, s0, n_runs=R, seed=0)
    theta = dist.sample((n,))
    J = -((theta - torch.tensor([0.2, 0.0, 0.0], dtype=torch.float64)) ** 2).sum(-1) * 50
    if outliers:  # diverging rollouts: astronomically bad returns next to ordinary ones
        J[:, :5] = -1e12
    stats = REPS(dist, n_episodes=n, eps=eps).observe(bandit(theta, J))
    for r in range(R):
        # sample-level bound: w ∝ exp(J / eta) with the reported eta has KL(w || uniform) = eps
        lw = torch.log_softmax(J[r] / stats["eta"][r], -1)
        kl_w = float((lw.exp() * (lw + math.log(n))).sum())
        assert kl_w == pytest.approx(eps, abs=1e-6) and float(stats["kl"][r]) == pytest.approx(eps, abs=1e-6)
        # the fitted Gaussian: KL(new || old) for diagonal Gaussians, by hand
        m1, s1 = dist.mean()[r], dist.std()[r]
        kl = float((torch.log(s0 / s1) + (s1 ** 2 + (m1 - mu0) ** 2) / (2 * s0 ** 2) - 0.5).sum())
        assert 0.8 * eps < kl < 1.1 * eps, kl


def test_reps_equal_returns_keep_the_distribution(bandit):
    dist = DiagonalGaussianDistribution(torch.zeros(P), 1.0, n_runs=R, seed=0)
    theta = dist.sample((N,))
    stats = REPS(dist, n_episodes=N, eps=0.1).observe(bandit(theta, torch.full((R, N), -3.0)))
    torch.testing.assert_close(dist.mean(), theta.mean(1))
    assert torch.isinf(stats["eta"]).all() and (stats["kl"] == 0).all()
