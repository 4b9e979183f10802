"""Learning on the 2-D LQR (A = B = Q = R = I, gamma 0.9, horizon 50, x0 = (10, 10)): GPOMDP, PGPE
and REPS reach within 2% of the Riccati-optimal return (the exact return of the learned mean
gain against that of the Riccati gain, both from the closed form), in every one of 4 runs.

Settings (100 episodes per update, standalone EpisodeRunner):
GPOMDP: Gaussian u = W'x + 0.1 eps from W = 0, adaptive eps 1e-2, 30 updates (the bench job);
PGPE: N(0, 0.1^2 I) over W (std learned), adaptive eps 3e-3, 30 updates;
REPS: N(0, 0.5^2 I) over W, KL bound 0.5, 10 updates.
"""
import pytest
import torch

from envs import LQREnv
from hcgl_torchrl.learners import GPOMDP, PGPE, REPS, AdaptiveStep, EpisodeRunner
from hcgl_torchrl.policies import BlackBoxPolicy, DiagonalGaussianDistribution, GaussianPolicy, LinearPolicy

R, N = 4, 100


def _setup(name):
    env = LQREnv([R, N], dtype=torch.float64, seed=0)
    if name == "GPOMDP":
        pol = GaussianPolicy(2, 2, std=0.1, n_runs=R, seed=1)
        return GPOMDP(pol, N, AdaptiveStep(1e-2), gamma=0.9), EpisodeRunner(env, pol), lambda: pol.W.detach(), 30
    std, iters = {"PGPE": (0.1, 30), "REPS": (0.5, 10)}[name]
    dist = DiagonalGaussianDistribution(torch.zeros(4), std, n_runs=R, seed=1)
    learner = PGPE(dist, N, AdaptiveStep(3e-3), gamma=0.9) if name == "PGPE" else REPS(dist, N, eps=0.5, gamma=0.9)
    runner = EpisodeRunner(env, BlackBoxPolicy(LinearPolicy(2, 2, n_runs=R), dist))
    return learner, runner, lambda: dist.mean().reshape(R, 2, 2), iters


@pytest.mark.slow
@pytest.mark.parametrize("name", ["GPOMDP", "PGPE", "REPS"])
def test_reaches_the_riccati_optimum(lqr, name):
    learner, runner, weights, iters = _setup(name)
    J_start = lqr.J_det(weights())
    for _ in range(iters):
        stats = learner.observe(runner.run())
        assert stats["updated"].all()
    J = lqr.J_det(weights())
    gap = (J - lqr.J_opt).abs() / abs(lqr.J_opt)
    assert (gap < 0.02).all(), (name, gap, J_start)
