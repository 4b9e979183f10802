"""The gradient matrices are exactly hcgl_torchrl's estimators applied to each reward feature as the
return (PGPE, GPOMDP, REINFORCE), chunking does not change GPOMDP, and the Hessian baselines match an
explicit per-sample computation."""
import pytest
import torch

from hcgl_torchrl.learners import GPOMDP, PGPE, REINFORCE, EpisodeBatch
from hcgl_torchrl.policies import DiagonalGaussianDistribution, GaussianPolicy
from irl.phase2 import gaussian_score, gpomdp_gradient, pgpe_gradient, pgpe_hessian, reinforce_gradient

G = torch.Generator().manual_seed(0)


def _rand(*shape):
    return torch.randn(*shape, generator=G, dtype=torch.float64)


def _batch(K, reward, score, mask=None, gamma=1.0):
    """EpisodeBatch with one 'run' per reward feature k (reward [K, N, T], score [N, T, P])."""
    K, N, T = reward.shape
    mask = torch.ones(N, T, dtype=torch.bool) if mask is None else mask
    disc = torch.where(mask, gamma ** torch.arange(T, dtype=torch.float64), 0.0)
    return EpisodeBatch(ready=torch.ones(K, dtype=torch.bool), reward=reward * mask, discount=disc.expand(K, N, T),
                        mask=mask.expand(K, N, T), length=mask.sum(-1).expand(K, N),
                        fields={"score": score.expand(K, *score.shape)})


def test_pgpe_component_baseline_is_the_learners_pgpe():
    N, P, K = 40, 3, 4
    theta, Phi = _rand(N, P), _rand(N, K)
    mu, cov = _rand(P), torch.diag(_rand(P).abs() + 0.5)
    s = gaussian_score(theta, mu, cov)
    dist = DiagonalGaussianDistribution(mu, cov.diagonal().sqrt(), n_runs=K, fixed_variance=True)
    ref = PGPE(dist, N, 1.0).estimate(_batch(K, Phi.T.unsqueeze(-1), s.unsqueeze(1)))   # [K, P]
    torch.testing.assert_close(pgpe_gradient(s, Phi, "component"), ref.T)
    torch.testing.assert_close(s, torch.stack([dist.grad_log_prob(theta.unsqueeze(0))[0]]).squeeze(0))


def test_optimal_baseline_matches_the_formula_and_is_rotation_invariant():
    N, P, K = 30, 3, 2
    s, Phi = _rand(N, P), _rand(N, K)
    w = (s * s).sum(-1)
    b = (w.unsqueeze(-1) * Phi).sum(0) / w.sum()
    torch.testing.assert_close(pgpe_gradient(s, Phi), sum(torch.outer(s[i], Phi[i] - b) for i in range(N)) / N)
    Q, _ = torch.linalg.qr(_rand(P, P))
    torch.testing.assert_close(pgpe_gradient(s @ Q.T, Phi), Q @ pgpe_gradient(s, Phi))
    torch.testing.assert_close(pgpe_gradient(s, Phi, "none"), s.T @ Phi / N)


@pytest.mark.parametrize("baseline", ["optimal", "component", "none"])
def test_hessian_against_explicit_per_sample_sums(baseline):
    N, P, K = 25, 2, 3
    s, Phi = _rand(N, P), _rand(N, K)
    prec = torch.tensor([[2.0, 0.3], [0.3, 1.0]], dtype=torch.float64)
    Gi = [torch.outer(s[i], s[i]) - prec for i in range(N)]
    H = pgpe_hessian(s, prec, Phi, baseline)
    for k in range(K):
        if baseline == "none":
            b = torch.zeros(P, P, dtype=torch.float64)
        elif baseline == "optimal":
            w = torch.stack([(g * g).sum() for g in Gi])
            b = (w * Phi[:, k]).sum() / w.sum() * torch.ones(P, P, dtype=torch.float64)
        else:
            w = torch.stack([g * g for g in Gi])
            b = (w * Phi[:, k, None, None]).sum(0) / w.sum(0)
        torch.testing.assert_close(H[k], sum(Gi[i] * (Phi[i, k] - b) for i in range(N)) / N)


def test_step_based_estimators_are_the_learners():
    N, T, P, K, gamma = 12, 7, 2, 3, 0.9
    psi, phi = _rand(N, T, P), _rand(N, T, K)
    mask = torch.ones(N, T, dtype=torch.bool)
    mask[3, 5:] = False
    mask[7, 2:] = False
    pol = GaussianPolicy(1, 2, std=1.0, n_runs=K)
    batch = _batch(K, phi.permute(2, 0, 1), psi, mask, gamma)
    ref = GPOMDP(pol, N, 1.0, gamma=gamma).estimate(batch)
    torch.testing.assert_close(gpomdp_gradient(psi, phi, mask, gamma), ref.T)
    torch.testing.assert_close(gpomdp_gradient(psi, phi, mask, gamma, chunk=3), ref.T)     # chunked == one pass
    ref_r = REINFORCE(pol, N, 1.0, gamma=gamma).estimate(batch)
    torch.testing.assert_close(reinforce_gradient(psi, phi, mask, gamma), ref_r.T)
