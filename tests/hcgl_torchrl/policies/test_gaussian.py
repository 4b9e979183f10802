"""Gaussian policies: log-densities and closed-form scores against torch.distributions + autograd,
sampling moments, run batching, seeding, parameter round trips."""
import math

import pytest
import torch
from torch.distributions import MultivariateNormal

from hcgl_torchrl.policies import (CholeskyGaussianPolicy, ConstantGaussianPolicy, DiagonalGaussianPolicy,
                                   GaussianPolicy, LogStdGaussianPolicy, StateStdGaussianPolicy)

R, E, D, K = 3, 5, 3, 2
COV = torch.tensor([[1.0, 0.3], [0.3, 0.5]], dtype=torch.float64)


def square(x):
    return torch.cat([x, x * x], -1)


def _psi(x):  # features of the state-dependent std: 1 and |x_0|
    return torch.cat([torch.ones_like(x[..., :1]), x[..., :1].abs()], -1)


# name -> (constructor, reference: (theta [P] of one run, phi(x) [N, f], x [N, D]) -> (mean [N, K], scale_tril [N, K, K]))
def _ref_fixed_std(th, phi, x):
    W = th.reshape(-1, K)
    return phi @ W, torch.diag(torch.tensor([0.5, 2.0], dtype=th.dtype)).expand(len(x), K, K)


def _ref_fixed_cov(th, phi, x):
    return phi @ th.reshape(-1, K), torch.linalg.cholesky(COV).expand(len(x), K, K)


def _ref_diag(th, phi, x):
    n = phi.shape[-1] * K
    return phi @ th[:n].reshape(-1, K), torch.diag_embed(th[n:].abs()).expand(len(x), K, K)


def _ref_logstd(th, phi, x):
    n = phi.shape[-1] * K
    return phi @ th[:n].reshape(-1, K), torch.diag_embed(th[n:].exp()).expand(len(x), K, K)


def _ref_state(th, phi, x):
    n = phi.shape[-1] * K
    sig = _psi(x) @ th[n:].reshape(2, K)
    return phi @ th[:n].reshape(-1, K), torch.diag_embed(sig.abs())


def _ref_chol(th, phi, x):
    n = phi.shape[-1] * K
    L = torch.zeros(K, K, dtype=th.dtype)
    L[0, 0], L[1, 0], L[1, 1] = th[n], th[n + 1], th[n + 2]  # row-major tril entries
    return phi @ th[:n].reshape(-1, K), L.expand(len(x), K, K)


CASES = {
    "fixed_std": (lambda: GaussianPolicy(D, K, std=[0.5, 2.0], n_runs=R, features=square, seed=0), _ref_fixed_std),
    "fixed_cov": (lambda: GaussianPolicy(D, K, cov=COV, n_runs=R, seed=0), _ref_fixed_cov),
    "diagonal": (lambda: DiagonalGaussianPolicy(D, K, std=[0.7, 1.3], n_runs=R, seed=0), _ref_diag),
    "log_std": (lambda: LogStdGaussianPolicy(D, K, std=[0.7, 1.3], n_runs=R, features=square, seed=0), _ref_logstd),
    "state_std": (lambda: StateStdGaussianPolicy(D, K, std_features=_psi, std_weights=[[0.5, 0.8], [0.3, 0.1]],
                                                 n_runs=R, seed=0), _ref_state),
    "cholesky": (lambda: CholeskyGaussianPolicy(D, K, cov=COV, n_runs=R, seed=0), _ref_chol),
}


def _randomise(pol, g):
    """Distinct parameters per run (keeping scales positive where they must be)."""
    th = pol.get_params()
    n = pol.n_features * K
    th[:, :n] = torch.randn(R, n, generator=g, dtype=th.dtype)
    th[:, n:] = th[:, n:] * (1 + 0.3 * torch.rand(R, th.shape[1] - n, generator=g, dtype=th.dtype))
    pol.set_params(th)
    return th


@pytest.mark.parametrize("name", list(CASES))
def test_log_prob_and_score_match_autograd(name):
    make, ref = CASES[name]
    pol = make()
    g = torch.Generator().manual_seed(1)
    th = _randomise(pol, g)
    x = torch.randn(R, E, D, generator=g, dtype=torch.float64)
    a = pol(x)
    assert a.shape == (R, E, K)
    lp, score = pol.log_prob(x, a), pol.grad_log_prob(x, a)
    assert lp.shape == (R, E) and score.shape == (R, E, pol.n_params)
    phi_fn = pol.features or (lambda v: v)
    for r in range(R):
        t = th[r].clone().requires_grad_()
        mean, L = ref(t, phi_fn(x[r]), x[r])
        ref_lp = MultivariateNormal(mean, scale_tril=L).log_prob(a[r])
        torch.testing.assert_close(lp[r], ref_lp.detach())
        for e in range(E):
            (gr,) = torch.autograd.grad(ref_lp[e], t, retain_graph=True)
            torch.testing.assert_close(score[r, e], gr)


@pytest.mark.parametrize("name", ["fixed_cov", "cholesky", "diagonal"])
def test_sample_moments(name):
    pol = CASES[name][0]()
    x = torch.ones(1, 20000, D, dtype=torch.float64)  # leading 1: broadcast over the runs
    a = pol(x)
    assert a.shape == (R, 20000, K)
    mean = pol.mean(x)[:, 0]
    z = a - mean.unsqueeze(1)
    cov = torch.einsum("rni,rnj->rij", z, z) / 20000
    want = COV if name != "diagonal" else torch.diag(torch.tensor([0.49, 1.69], dtype=torch.float64))
    torch.testing.assert_close(z.mean(1), torch.zeros(R, K, dtype=torch.float64), atol=0.03, rtol=0)
    torch.testing.assert_close(cov, want.expand(R, K, K), atol=0.05, rtol=0)


def test_flat_layout_with_runs_equals_run_major():
    pol = CASES["cholesky"][0]()
    _randomise(pol, torch.Generator().manual_seed(2))
    x = torch.randn(R, E, D, dtype=torch.float64)
    a = torch.randn(R, E, K, dtype=torch.float64)
    runs = torch.arange(R).repeat_interleave(E)
    torch.testing.assert_close(pol.grad_log_prob(x.reshape(-1, D), a.reshape(-1, K), runs=runs),
                               pol.grad_log_prob(x, a).reshape(R * E, -1))
    torch.testing.assert_close(pol.log_prob(x.reshape(-1, D), a.reshape(-1, K), runs=runs),
                               pol.log_prob(x, a).reshape(-1))


def test_own_generator_and_seed():
    x = torch.zeros(R, E, D)
    a1 = GaussianPolicy(D, K, std=1.0, n_runs=R, seed=7)(x)
    torch.manual_seed(123)  # the global RNG plays no part
    a2 = GaussianPolicy(D, K, std=1.0, n_runs=R, seed=7)(x)
    assert a1.dtype == torch.float32 and torch.equal(a1, a2)
    assert not torch.equal(a1, GaussianPolicy(D, K, std=1.0, n_runs=R, seed=8)(x))


def test_params_round_trip_and_shape_errors():
    pol = CASES["state_std"][0]()
    th = torch.arange(R * pol.n_params, dtype=torch.float64).reshape(R, -1)
    pol.set_params(th)
    assert torch.equal(pol.get_params(), th) and pol.n_params == D * K + 2 * K
    assert torch.equal(pol.W[1], th[1, :D * K].reshape(D, K))
    with pytest.raises(ValueError, match=r"\[3, 10\]"):
        pol.set_params(th[:, :-1])
    with pytest.raises(ValueError, match="R = 3"):
        pol(torch.zeros(2, E, D))
    sd = pol.state_dict()
    pol2 = CASES["state_std"][0]()
    pol2.load_state_dict(sd)
    assert torch.equal(pol2.get_params(), th)


def test_constant_mean_gaussian_ignores_the_state():
    pol = ConstantGaussianPolicy([75.0, 75.0], [40.0, 40.0], n_runs=2, seed=0)
    x1, x2 = torch.zeros(2, 4, 5), torch.randn(2, 4, 5) * 100
    assert torch.equal(pol.mean(x1), torch.full((2, 4, 2), 75.0, dtype=torch.float64))
    assert torch.equal(pol.mean(x2), pol.mean(x1))
    assert pol.n_params == 2 and torch.equal(pol.get_params(), torch.full((2, 2), 75.0, dtype=torch.float64))
    a = torch.tensor([[[115.0, 35.0]]], dtype=torch.float64).expand(2, 1, 2)
    # d log N / d mu = (a - mu) / sigma^2 = (40 / 1600, -40 / 1600)
    torch.testing.assert_close(pol.grad_log_prob(x1[:, :1], a)[:, 0], torch.tensor([[0.025, -0.025]] * 2,
                                                                                    dtype=torch.float64))
    lp = -0.5 * 2 - 2 * math.log(40.0) - math.log(2 * math.pi)
    torch.testing.assert_close(pol.log_prob(x1[:, :1], a)[:, 0], torch.full((2,), lp, dtype=torch.float64))
