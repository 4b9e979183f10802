"""GIRL and EM-IRL on the 2-D LQR: close to omega*; GIRL's streaming accumulation (the experiments')
equals girl_terms on stored trajectories."""
import torch

from envs.lqr import LQREnv
from irl import DiagonalGainModel
from irl.experiments.lqr import LQRFeatures
from irl.experiments.common import rollout
from irl.phase2 import em_irl, girl, girl_terms
from irl.phase2.gradients import GPOMDPAccumulator
from irl_helpers import expert_theta


def test_girl_recovers_omega_and_streaming_matches():
    mu, _, omega = expert_theta(2, 1)
    g = torch.Generator().manual_seed(0)
    model, feats = DiagonalGainModel(2), LQRFeatures(2)
    acc = GPOMDPAccumulator(0.9)
    ones = torch.ones(1, 300, 1, dtype=torch.bool)
    obs = lambda t, x, u, x2, phi: acc.add(model.score(x, u, mu, 0.05).unsqueeze(-2), phi.unsqueeze(-2), ones)  # noqa: E731
    act = lambda x, t: mu * x + 0.05 * torch.randn(x.shape, generator=g, dtype=torch.float64)  # noqa: E731
    demos, _ = rollout(LQREnv([1, 300], dim=2, dtype=torch.float64, seed=1), act, 50, feats, 0.9, on_step=obs)
    M, _ = girl_terms(model, demos, mu.expand(1, 2), 0.05, feats, 0.9)
    torch.testing.assert_close(acc.matrix(), M)
    est = girl(model, demos, mu.expand(1, 2), 0.05, feats, 0.9)[0]
    assert float((est.omega - omega).norm()) < 0.05
    est_r = girl(model, demos, mu.expand(1, 2), 0.05, feats, 0.9, estimator="reinforce")[0]
    assert float((est_r.omega - omega).norm()) < 0.2


def test_em_irl_on_known_distribution():
    mu, theta, omega = expert_theta(2, 300, seed=2)
    _, Phi = rollout(LQREnv([1, 300], dim=2, dtype=torch.float64, seed=3), lambda x, t: theta * x, 50,
                     LQRFeatures(2), 0.9, keep=False)
    est = em_irl(theta, Phi[0], mu, 1e-3 * torch.eye(2, dtype=torch.float64))
    assert float((est.omega - omega).norm()) < 0.05 and est.method == "em_irl"
