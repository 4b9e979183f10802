"""Value learners plugged into a control graph: the block's policy and learner share the network."""
import torch

from hcgl_torchrl import ACTION, REWARD, STATE, ControlBlock, ControlGraph, RewardAccumulator
from hcgl_torchrl.value import BoltzmannModule, DQNLearner, Power, QLambdaLearner


def test_dqn_block_collects_learns_and_acts(tiny_env):
    R, E = 2, 3
    explore = BoltzmannModule(Power(scale=1.0, exponent=0.2), n_runs=R, seed=0)
    L = DQNLearner(1, 2, n_runs=R, hidden=(8,), batch_size=4, initial_size=6, max_size=50, exploration=explore)
    g = ControlGraph()
    g.add("C", ControlBlock(L.policy, L, horizon=3))
    g.add("acc", RewardAccumulator("discounted", 0.99))
    g.data(STATE, "C").data("C", ACTION).data(REWARD, "acc").alarm("C", "acc").reward("acc", "C")
    env = tiny_env(torch.zeros(R, E), horizon=8)
    pol = g.compile(env=env)
    tenv = pol.wrap_env(env)
    batch = tenv.rollout(16, pol, break_when_any_done=False)
    a = batch["action"]
    assert a.shape == (R, E, 16, 1) and set(a.unique().tolist()) <= {0.0, 1.0}
    stats = pol.learn(batch)["C"]
    n = L.buffer.counts
    assert n.sum() > 0 and stats["buffer_min"] == int(n.min())
    assert torch.equal(explore.t, n)                  # the temperature schedule counts this run's decisions
    assert stats["updates"] == L.n_updates > 0
    assert 0 < stats["exploration"] < 1


def test_q_lambda_block(tiny_env):
    R, E = 1, 2
    L = QLambdaLearner(1, 2, n_runs=R, n_envs=E, gamma=0.9, lr=0.1)       # the state is the feature
    g = ControlGraph()
    g.add("C", ControlBlock(L.policy, L))
    g.data(STATE, "C").data("C", ACTION).reward(REWARD, "C")
    env = tiny_env(torch.ones(R, E), horizon=5)
    pol = g.compile(env=env)
    stats = pol.learn(pol.wrap_env(env).rollout(10, pol, break_when_any_done=False))["C"]
    assert stats["transitions"] == R * E * 10 and float(L.qnet.weight.detach().abs().sum()) > 0
