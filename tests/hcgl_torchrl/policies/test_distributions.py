"""Parameter distributions: scores against torch.distributions + autograd, the weighted MLE by hand,
sampling shapes and moments."""
import pytest
import torch
from torch.distributions import MultivariateNormal

from hcgl_torchrl.policies import CholeskyGaussianDistribution, DiagonalGaussianDistribution

R, N, P = 3, 6, 3
MU = torch.tensor([[0.0, 1.0, -1.0], [2.0, 0.0, 0.5], [1.0, 1.0, 1.0]], dtype=torch.float64)
COV = torch.tensor([[1.0, 0.2, 0.0], [0.2, 0.8, -0.1], [0.0, -0.1, 0.5]], dtype=torch.float64)


def _diag(fixed=False):
    return DiagonalGaussianDistribution(MU, torch.tensor([0.5, 1.0, 2.0]), n_runs=R, seed=0, fixed_variance=fixed)


def _chol(fixed=False):
    return CholeskyGaussianDistribution(MU, COV, n_runs=R, seed=0, fixed_variance=fixed)


def _ref_diag(rho):
    return rho[:P], torch.diag(rho[P:].abs())


def _ref_chol(rho):
    L = torch.zeros(P, P, dtype=rho.dtype)
    i = torch.tril_indices(P, P)
    L = L.index_put((i[0], i[1]), rho[P:])
    return rho[:P], L


@pytest.mark.parametrize("make,ref", [(_diag, _ref_diag), (_chol, _ref_chol)])
@pytest.mark.parametrize("fixed", [False, True])
def test_score_matches_autograd(make, ref, fixed):
    d = make(fixed)
    theta = d.sample((N,))
    assert theta.shape == (R, N, P)
    score = d.grad_log_prob(theta)
    assert score.shape == (R, N, d.n_params) and d.n_params == (P if fixed else {"Diag": 2 * P}.get(
        type(d).__name__[:4], P + P * (P + 1) // 2))
    full = torch.cat([d.mu.detach(), (d.sigma if hasattr(d, "sigma") else d.L_entries).detach()], -1)
    for r in range(R):
        rho = full[r].clone().requires_grad_()
        mean, L = ref(rho)
        lp = MultivariateNormal(mean, scale_tril=L).log_prob(theta[r])
        torch.testing.assert_close(d.log_prob(theta)[r], lp.detach())
        for i in range(N):
            (g,) = torch.autograd.grad(lp[i], rho, retain_graph=True)
            torch.testing.assert_close(score[r, i], g[:score.shape[-1]])


@pytest.mark.parametrize("unbiased", [False, True])
def test_weighted_mle_by_hand(unbiased):
    g = torch.Generator().manual_seed(0)
    theta = torch.randn(R, N, P, generator=g, dtype=torch.float64)
    w = torch.rand(R, N, generator=g, dtype=torch.float64)
    for r in range(R):
        sw = float(w[r].sum())
        Z = sw - float((w[r] ** 2).sum()) / sw if unbiased else sw
        mu = sum(w[r, i] * theta[r, i] for i in range(N)) / sw
        cov = sum(w[r, i] * torch.outer(theta[r, i] - mu, theta[r, i] - mu) for i in range(N)) / Z
        d = DiagonalGaussianDistribution(torch.zeros(P), 1.0, n_runs=R, unbiased=unbiased)
        rho = d.mle(theta, w)
        torch.testing.assert_close(rho[r, :P], mu)
        torch.testing.assert_close(rho[r, P:], torch.diagonal(cov).sqrt())
        c = CholeskyGaussianDistribution(torch.zeros(P), n_runs=R, unbiased=unbiased)
        c.set_params(c.mle(theta, w))
        torch.testing.assert_close(c.mean()[r], mu)
        torch.testing.assert_close(c.cov()[r], cov)


def test_fixed_variance_fits_only_the_mean():
    d = DiagonalGaussianDistribution(torch.zeros(P), 0.3, n_runs=R, fixed_variance=True)
    theta = torch.randn(R, N, P, dtype=torch.float64)
    rho = d.mle(theta, torch.ones(R, N, dtype=torch.float64))
    assert rho.shape == (R, P)
    d.set_params(rho)
    torch.testing.assert_close(d.mean(), theta.mean(1))
    assert torch.equal(d.std(), torch.full((R, P), 0.3, dtype=torch.float64))


def test_sample_moments_and_seed():
    c = _chol()
    th = c.sample((40000,))
    z = th - MU.unsqueeze(1)
    torch.testing.assert_close(torch.einsum("rni,rnj->rij", z, z) / 40000, COV.expand(R, P, P), atol=0.04, rtol=0)
    torch.testing.assert_close(th.mean(1), MU, atol=0.03, rtol=0)
    assert torch.equal(_chol().sample((3,)), _chol().sample((3,)))
    assert c.sample().shape == (R, P)
