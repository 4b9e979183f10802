"""The gradient estimators are unbiased: on a 2-D LQR the exact return of a linear-Gaussian policy
is a closed form (mean/covariance propagation, conftest.lqr_moments), so autograd gives the true
gradient; each estimator's mean over independent replicas (the runs) lies within 4 standard errors
of it, and those errors are small (the check has teeth)."""
import pytest
import torch

from envs import LQREnv
from hcgl_torchrl.learners import ENAC, GPOMDP, PGPE, REINFORCE, EpisodeRunner
from hcgl_torchrl.policies import BlackBoxPolicy, DiagonalGaussianDistribution, GaussianPolicy, LinearPolicy

REPLICAS, N, T, GAMMA = 20, 2000, 10, 0.9
W0 = torch.tensor([[-0.3, 0.1], [0.0, -0.5]], dtype=torch.float64)


def _check(est, truth, max_rel_se=0.05, extra_se=None):
    mean, se = est.mean(0), est.std(0) / est.shape[0] ** 0.5
    if extra_se is not None:
        se = (se ** 2 + extra_se ** 2).sqrt()
    assert se.norm() < max_rel_se * truth.norm(), (se, truth)
    assert ((mean - truth).abs() <= 4 * se).all(), ((mean - truth) / se, mean, truth)


@pytest.fixture(scope="module")
def step_based():
    std = 0.5
    policy = GaussianPolicy(2, 2, std=std, weights=W0, n_runs=REPLICAS, seed=1)
    env = LQREnv([REPLICAS, N], dtype=torch.float64, seed=0, horizon=T, gamma=GAMMA)
    data = EpisodeRunner(env, policy).run()
    return policy, data, std


@pytest.mark.parametrize("cls", [REINFORCE, GPOMDP, ENAC])
def test_step_based_estimators_are_unbiased(step_based, lqr, cls):
    policy, data, std = step_based
    W = W0.clone().requires_grad_()
    J, C = lqr.moments(W, std, T, GAMMA)
    grad = torch.autograd.grad(J, W)[0].reshape(-1)       # row-major, as the policy's W
    # sampled returns agree with the closed form (checks the reference itself)
    ret = data.episodes["return"]
    assert abs(float(ret.mean()) - float(J.detach())) < 4 * float(ret.std()) / len(ret) ** 0.5
    learner = cls(policy, n_episodes=N, step=0.0, gamma=GAMMA)
    batch = learner.ingest(data)
    assert bool(batch.ready.all()) and batch.reward.shape == (REPLICAS, N, T)
    est = learner.estimate(batch)
    if cls is ENAC:  # natural gradient F^-1 grad J, F = sum_t E[x x'] (x) Sigma^-1 (trajectory Fisher)
        F = torch.kron(C.detach(), torch.eye(2, dtype=torch.float64) / std ** 2)
        grad = torch.linalg.solve(F, grad)
    _check(est, grad)


def test_pgpe_gradient_is_unbiased(lqr):
    rho, sigma = W0.reshape(-1), torch.tensor([0.05, 0.1, 0.08, 0.05], dtype=torch.float64)
    dist = DiagonalGaussianDistribution(rho, sigma, n_runs=REPLICAS, seed=3)
    env = LQREnv([REPLICAS, N], dtype=torch.float64, seed=4, horizon=T, gamma=GAMMA)
    data = EpisodeRunner(env, BlackBoxPolicy(LinearPolicy(2, 2, n_runs=REPLICAS), dist)).run()
    learner = PGPE(dist, n_episodes=N, step=0.0, gamma=GAMMA)
    est = learner.estimate(learner.ingest(data))                               # [R, 8]: d/dmu, d/dsigma
    # truth by the pathwise derivative: d/drho E[J(rho + sigma eps)] = E[grad J], d/dsigma = E[grad J * eps]
    g = torch.Generator().manual_seed(5)
    eps = torch.randn(100000, 4, generator=g, dtype=torch.float64)
    th = (rho + sigma * eps).requires_grad_()
    (gJ,) = torch.autograd.grad(lqr.J_det(th.reshape(-1, 2, 2), T, GAMMA).sum(), th)
    path = torch.cat([gJ, gJ * eps], -1)
    truth, path_se = path.mean(0), path.std(0) / path.shape[0] ** 0.5
    _check(est[:, :4], truth[:4], extra_se=path_se[:4])
    _check(est[:, 4:], truth[4:], max_rel_se=0.15, extra_se=path_se[4:])


def test_gpomdp_chunks_equal_the_formula_written_out():
    """GPOMDP.estimate works in chunks of components; on a small random batch with chunks of 8 of 13
    components (the last one short), it equals the docstring's formula evaluated term by term."""
    g = torch.Generator().manual_seed(3)
    R, n, T, P = 2, 3, 4, 13
    length = torch.tensor([[4, 2, 1], [3, 4, 2]])
    mask = torch.arange(T).expand(R, n, T) < length.unsqueeze(-1)
    psi = torch.randn(R, n, T, P, generator=g, dtype=torch.float64) * mask.unsqueeze(-1)
    reward = torch.randn(R, n, T, generator=g, dtype=torch.float64) * mask
    discount = torch.where(mask, 0.9 ** torch.arange(T, dtype=torch.float64), torch.zeros((), dtype=torch.float64))
    from hcgl_torchrl.learners.buffer import EpisodeBatch
    batch = EpisodeBatch(ready=torch.ones(R, dtype=torch.bool), reward=reward, discount=discount, mask=mask,
                         length=length, fields={"score": psi})
    expected = torch.zeros(R, P, dtype=torch.float64)
    for r in range(R):
        for k in range(P):
            for j in range(T):
                eps = [i for i in range(n) if length[r, i] > j]           # episodes that reach decision j
                c = {i: float(psi[r, i, :j + 1, k].sum()) for i in eps}
                dr = {i: float(discount[r, i, j] * reward[r, i, j]) for i in eps}
                den = sum(c[i] ** 2 for i in eps)
                b = sum(c[i] ** 2 * dr[i] for i in eps) / den if den > 0 else 0.0
                expected[r, k] += sum(c[i] * (dr[i] - b) for i in eps) / n
    learner = GPOMDP.__new__(GPOMDP)
    learner.chunk_elements = 8 * R * n * T
    assert torch.allclose(learner.estimate(batch), expected, rtol=1e-12, atol=1e-12)
