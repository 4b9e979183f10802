"""Learners inside a compiled ControlGraph on the LQR: GPOMDP moves the gain along the true gradient,
PGPE (through BlackBoxPolicy's carried theta) improves J."""
import torch

from envs import LQREnv
from hcgl_torchrl import ACTION, REWARD, STATE, ControlBlock, ControlGraph
from hcgl_torchrl.learners import GPOMDP, PGPE, AdaptiveStep
from hcgl_torchrl.policies import BlackBoxPolicy, DiagonalGaussianDistribution, GaussianPolicy, LinearPolicy

R, E = 2, 100


def _graph(policy, learner):
    g = ControlGraph()
    g.add("C", ControlBlock(policy, learner=learner, gamma=0.9))
    g.data(STATE, "C").data("C", ACTION).reward(REWARD, "C")
    env = LQREnv([R, E], dtype=torch.float64, seed=0)
    pol = g.compile(env=env)
    return pol, pol.wrap_env(env)


def test_gpomdp_in_a_control_block_follows_the_true_gradient(lqr):
    W0, std = -0.2 * torch.eye(2, dtype=torch.float64), 0.1
    policy = GaussianPolicy(2, 2, std=std, weights=W0, n_runs=R, seed=0)
    pol, tenv = _graph(policy, GPOMDP(policy, n_episodes=E, step=AdaptiveStep(1e-3), gamma=0.9))
    batch = tenv.rollout(50, pol, break_when_any_done=False)      # one 50-step episode per env
    stats = pol.learn(batch)
    assert stats["C"]["updated"].all()
    W = W0.clone().requires_grad_()
    (grad,) = torch.autograd.grad(lqr.moments(W, std, 50, 0.9)[0], W)
    delta = policy.get_params() - W0.reshape(1, -1)
    cos = delta @ grad.reshape(-1) / (delta.norm(dim=-1) * grad.norm())
    assert (cos > 0.9).all(), cos
    torch.testing.assert_close(delta.norm(dim=-1), torch.full((R,), 1e-3 ** 0.5, dtype=torch.float64))
    J0 = lqr.moments(W0, std, 50, 0.9)[0]
    J1 = lqr.moments(policy.W.detach(), std, 50, 0.9)[0]
    assert (J1 > J0).all()


def test_pgpe_in_a_control_block_improves_J(lqr):
    dist = DiagonalGaussianDistribution(torch.zeros(4), 0.1, n_runs=R, seed=0)
    pol, tenv = _graph(BlackBoxPolicy(LinearPolicy(2, 2, n_runs=R), dist),
                       PGPE(dist, n_episodes=E, step=AdaptiveStep(1e-2), gamma=0.9))
    J0 = lqr.J_det(dist.mean().reshape(R, 2, 2))
    for _ in range(6):
        batch = tenv.rollout(50, pol, break_when_any_done=False)   # one 50-step episode per env
        theta = batch["next", "hcgl", "C", "state", "policy", "theta"]
        assert (theta == theta[:, :, :1]).all() and theta.std(1).min() > 0  # held per episode, drawn per env
        assert pol.learn(batch)["C"]["updated"].all()
    J1 = lqr.J_det(dist.mean().reshape(R, 2, 2))
    assert (J1 > J0 + 0.5 * (lqr.J_opt - J0)).all(), (J0, J1, lqr.J_opt)
