"""LossPolicy in a control block: log-probs recorded at acting time, deterministic evaluation."""
import math

import torch

from hcgl_torchrl import ACTION, REWARD, STATE, ControlBlock, ControlGraph
from hcgl_torchrl.learners.torchrl_loss import ppo_learner, sac_learner


def _tanh_normal_log_prob(a, loc, scale, low, high):
    """log-density of a = low + (high - low) (tanh(z) + 1) / 2, z ~ N(loc, scale), by change of variables."""
    half = (high - low) / 2
    y = (a - (low + high) / 2) / half
    z = torch.atanh(y)
    log_n = -0.5 * ((z - loc) / scale) ** 2 - torch.log(scale) - 0.5 * math.log(2 * math.pi)
    return (log_n - torch.log(half * (1 - y ** 2))).sum(-1)


def test_recorded_log_prob_is_that_of_the_action_taken(tiny_env):
    R, E = 2, 3
    L = ppo_learner(1, [-2.0], [2.0], R, hidden=(8,), batch_size=4, frames_per_update=8, seed=1)
    g = ControlGraph()
    g.add("C", ControlBlock(L.policy, learner=L))
    g.data(STATE, "C").data("C", ACTION).reward(REWARD, "C")
    env = tiny_env(torch.linspace(-0.5, 0.5, R * E).reshape(R, E) * 0.1, horizon=4)
    pol = g.compile(env=env)
    batch = pol.wrap_env(env).rollout(6, pol, break_when_any_done=False)
    tr = pol.induced(batch)["C"].transitions
    assert tr.batch_size[0] > 0 and "records" in tr.keys()
    lp = tr["records", "log_prob"][:, 0]
    # the actor's (loc, scale) on each transition's state, per run; then the density by hand
    params = L.policy.actor.module[0]
    for r in range(R):
        m = tr["run"] == r
        x = torch.zeros(R, int(m.sum()), 1)
        x[r] = tr["state"][m]
        out = params(x)
        loc, scale = out[0][r], out[1][r]
        expected = _tanh_normal_log_prob(tr["action"][m], loc, scale, -2.0, 2.0)
        assert torch.allclose(lp[m], expected, atol=1e-4), (lp[m], expected)


def test_records_do_not_change_other_blocks_keys(tiny_env):
    """A policy without records() adds no record keys; with it the block writes ("hcgl", b, "rec", name)."""
    R, E = 1, 2
    L = sac_learner(1, [-1.0], [1.0], R, hidden=(4,))
    P = ppo_learner(1, [-1.0], [1.0], R, hidden=(4,), batch_size=4, frames_per_update=8)
    assert ControlBlock(L.policy, learner=L)._records == {}
    g = ControlGraph()
    g.add("C", ControlBlock(P.policy, learner=P))
    g.data(STATE, "C").data("C", ACTION).reward(REWARD, "C")
    pol = g.compile(env=tiny_env(torch.zeros(R, E)))
    assert ("hcgl", "C", "rec", "log_prob") in pol.block("C").out_keys


def test_evaluation_acts_deterministically_without_draws():
    R = 2
    L = sac_learner(3, [-1.0], [1.0], R, hidden=(8,))
    x = torch.randn(R, 5, 3, generator=torch.Generator().manual_seed(0))
    a1, a2 = L.policy(x), L.policy(x)
    assert not torch.equal(a1, a2)                       # training: sampled, the owned stream moves on
    L.policy.train(False)
    s = L.policy.rng.state.clone()
    e1, e2 = L.policy(x), L.policy(x)
    assert torch.equal(e1, e2) and torch.equal(L.policy.rng.state, s)
    loc = L.policy.actor.module[0](x)[0]
    assert torch.allclose(e1, torch.tanh(loc), atol=1e-5)   # TanhNormal's deterministic value on [-1, 1]
