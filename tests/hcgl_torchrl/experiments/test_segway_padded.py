"""SegwayPaddedEnv (the synchronous-wave Segway of docs/segway.md): returns equal the plain env's
(computed here by direct steps of envs.SegwayEnv), the absorbing state after a fall, the end of
a wave, R_L = 0 in the absorbing state, and the update batches it gives: one C_L update per wave of
E episodes, equal to the RWR weighted mean of that wave's gains (weights from the plain env)."""
import math

import pytest
import torch

from envs import SegwayEnv
from hcgl_torchrl.experiments.segway import (ABSORBED_ALPHA, GainPolicy, LowReward, SegwayFlatPolicy,
                                             SegwayPaddedEnv, hcgl_agent, position, segway_errors)

K_GOOD = (0.19, 9.4, 1.44, 0.216)     # balances for the whole horizon (test_segway.py)
K_FALL = (0.0, 0.5, 0.5, 0.5)        # too weak: falls within ~30 steps


def _plain(theta, T, gamma=0.99):
    """(J env, J of R_L, L) of the composed policy with fixed gains, plain env, direct steps."""
    env = SegwayEnv([1], dtype=torch.float64)
    x = env.reset()["observation"]
    th = torch.tensor([theta], dtype=torch.float64)
    J = JL = 0.0
    g = 1.0
    for t in range(T):
        x, r, term = env._dynamics(x, SegwayFlatPolicy().act_with(x, th))
        e = segway_errors(x, th[:, :1].abs() * position(x))
        rl = -float((e * e * torch.tensor([3.0, 0.1, 0.1], dtype=torch.float64)).sum()) if not bool(term) else -1e4
        J, JL, g = J + g * float(r), JL + g * rl, g * gamma
        if bool(term):
            return J, JL, t + 1
    return J, JL, T


def _fixed(agent, theta, R):
    for name, mu in (("C_H", theta[:1]), ("C_L", theta[1:])):
        d = agent.block(name).policy.distribution
        d.set_params(torch.tensor([list(mu) + [0.0] * len(mu)] * R, dtype=torch.float64))


def test_fall_then_absorbing_state_with_zero_reward_until_the_horizon():
    env = SegwayPaddedEnv([2], dtype=torch.float64, horizon=80, wave_quantum=40)
    th = torch.tensor([K_FALL, K_GOOD], dtype=torch.float64)   # env 0 falls, env 1 balances
    td = env.reset()
    _, _, L_fall = _plain(K_FALL, 80)
    assert L_fall < 40
    rewards, obs, dones, terms = [], [], [], []
    for _ in range(80):
        td["action"] = SegwayFlatPolicy().act_with(td["observation"], th)
        nxt = env.step(td)["next"]
        rewards.append(nxt["reward"][:, 0]); obs.append(nxt["observation"]); dones.append(nxt["done"][:, 0])
        terms.append(nxt["terminated"][:, 0])
        td = nxt.select("observation", "t")
    r, o, d = torch.stack(rewards), torch.stack(obs), torch.stack(dones)
    k = L_fall - 1                                     # index of the falling transition
    assert float(r[k, 0]) == -10000.0 and bool((r[k + 1:, 0] == 0).all())
    assert torch.equal(o[k + 1:, 0], torch.tensor([0.0, ABSORBED_ALPHA, 0.0, 0.0], dtype=torch.float64).expand(80 - k - 1, 4))
    # nobody's episode ends before the horizon (env 1 is still up); then env 0 terminated, env 1 truncated
    assert not bool(d[:-1].any()) and bool(d[-1].all())
    assert bool(terms[-1][0]) and not bool(terms[-1][1])


def test_wave_ends_when_every_env_has_fallen():
    """... at the first multiple of wave_quantum after the last fall."""
    env = SegwayPaddedEnv([3], dtype=torch.float64, wave_quantum=10)
    th = torch.tensor([K_FALL] * 3, dtype=torch.float64)
    td = env.reset()
    _, _, L_fall = _plain(K_FALL, 1500)
    for t in range(1, 100):
        td["action"] = SegwayFlatPolicy().act_with(td["observation"], th)
        nxt = env.step(td)["next"]
        if bool(nxt["done"].any()):
            break
        td = nxt.select("observation", "t")
    assert L_fall == 12 and t == 20 and bool(nxt["done"].all()) and bool(nxt["terminated"].all())
    with pytest.raises(ValueError, match="wave_quantum must be a positive divisor of the horizon"):
        SegwayPaddedEnv([3], wave_quantum=7)


def test_low_reward_is_zero_in_the_absorbing_state():
    x = torch.tensor([[0.0, ABSORBED_ALPHA, 0.0, 0.0], [0.0, 1.6, 0.0, 0.0]])
    e = torch.tensor([[ABSORBED_ALPHA, 0.0, 0.0], [1.6, 0.0, 0.0]])
    assert LowReward()(e, x).flatten().tolist() == [0.0, -10000.0]


def test_graph_returns_equal_the_plain_envs():
    """Every env's discounted return on the padded env, through the graph, equals the direct plain
    rollout's; the wave lasts the horizon, or ends when both envs have fallen."""
    from hcgl_torchrl.experiments.segway import evaluate_first_episodes

    for theta in (K_GOOD, K_FALL):
        env = SegwayPaddedEnv([1, 2], dtype=torch.float64, horizon=120, wave_quantum=40)
        agent = hcgl_agent(runs=1, seed=1).compile(env=env)
        _fixed(agent, theta, 1)
        J, L = evaluate_first_episodes(agent, env, per_env=1)
        J_ref, _, L_ref = _plain(theta, 120)
        assert math.isclose(float(J[0]), J_ref, rel_tol=1e-9)
        assert L_ref == (120 if theta == K_GOOD else 12) and float(L[0]) == (120 if theta == K_GOOD else 40)


def test_one_low_level_update_per_wave_from_that_waves_episodes():
    """E = 4 envs per run, C_L fit every 4 episodes, a 60-step horizon: after one wave C_L's mean is
    the RWR weighted mean of the wave's 4 gains, with the weights exp(beta (J_i - max J)) of their
    R_L returns computed on the plain env (long and short episodes alike)."""
    R, E, T, beta = 2, 4, 60, 2e-3
    env = SegwayPaddedEnv([R, E], dtype=torch.float64, horizon=T, seed=0, wave_quantum=T)
    agent = hcgl_agent(runs=R, seed=3, high={"sigma": 0.0}, low={"fit_every": E, "beta": beta,
                                                                    "mu": list(K_GOOD[1:]), "sigma": 2.0}).compile(env=env)
    agent.block("C_H").frozen = True
    agent.train(True)
    batch = agent.wrap_env(env).rollout(T, agent, break_when_any_done=False)
    # the first wave: every env's episode ends at the same step (the horizon here)
    assert bool(batch["next", "done"][..., -1, 0].all()) and not bool(batch["next", "done"][..., :-1, 0].any())
    theta = batch["next", "hcgl", "C_L", "state", "policy", "theta"][:, :, 0]          # [R, E, 3]
    mu0 = agent.block("C_L").policy.distribution.mean().clone()
    stats = agent.learn(batch)
    assert stats["C_L"]["updates"].tolist() == [1] * R
    JL = torch.tensor([[_plain((0.0, *theta[r, i].tolist()), T)[1] for i in range(E)] for r in range(R)],
                      dtype=torch.float64)
    lengths = [[_plain((0.0, *theta[r, i].tolist()), T)[2] for i in range(E)] for r in range(R)]
    assert min(min(x) for x in lengths) < T        # some episodes fell, and they count
    w = torch.exp(beta * (JL - JL.max(-1, keepdim=True).values))
    expected = (w.unsqueeze(-1) * theta).sum(1) / w.sum(-1, keepdim=True)
    mu = agent.block("C_L").policy.distribution.mean()
    assert not torch.allclose(mu, mu0)
    assert torch.allclose(mu, expected, rtol=1e-6, atol=1e-9)


def test_synchronous_reference_side_by_side_equals_alone():
    """Agents run side by side in one batch give the results they give alone (same seeds), and a
    bad agent name is named."""
    from hcgl_torchrl.experiments.segway import synchronous_reference

    kw = dict(runs=2, epochs=1, eval_epochs=(0, 1), env_kwargs={"horizon": 40}, dtype=torch.float64)
    both = synchronous_reference(("rwr_rwr", "flat_reps"), **kw)
    for a in ("rwr_rwr", "flat_reps"):
        alone = synchronous_reference(a, **kw)
        # equal up to rounding: a row's floating-point result may depend on its place in the batch
        # (vectorised kernels; seen at 2e-9 relative on one CPU)
        for e in (0, 1):
            assert alone[e] == pytest.approx(both[a][e], rel=1e-6)
        assert torch.allclose(torch.tensor(alone["final"]["mean"]), torch.tensor(both[a]["final"]["mean"]), rtol=1e-6)
    with pytest.raises(ValueError, match="agent must be one of"):
        synchronous_reference("rwr", **kw)


def test_synchronous_reference_high_level_learner_follows_the_pair():
    """C_H is frozen for 2 epochs (the pairs agree up to epoch 2) and then fitted by the pair's own
    high-level learner: RWR/RWR and REPS/RWR part at epoch 3 (an earlier version fitted REPS for both)."""
    from hcgl_torchrl.experiments.segway import synchronous_reference

    kw = dict(runs=2, epochs=3, eval_epochs=(2, 3), env_kwargs={"horizon": 40}, dtype=torch.float64)
    # each pair alone, so both compute in the same batch places: bitwise equal while C_H is frozen
    # (side by side, rounding that depends on the place in the batch grows over 2 epochs of Segway)
    out = {a: synchronous_reference(a, **kw) for a in ("rwr_rwr", "reps_rwr")}
    assert out["rwr_rwr"][2] == out["reps_rwr"][2]
    h_rwr = torch.tensor(out["rwr_rwr"]["final"]["mean"])[:, 0]
    h_reps = torch.tensor(out["reps_rwr"]["final"]["mean"])[:, 0]
    assert not torch.allclose(h_rwr, h_reps)
    # RWR with beta_high = 1e-2 on returns thousands apart puts the mean on (near) one draw; the
    # KL-bounded REPS step of eps = 0.05 moves it by a fraction of its std 0.02 from 0
    assert float(h_reps.abs().max()) < 0.02


def test_best_fixed_gains_is_the_return_of_its_gains_and_beats_the_start():
    from hcgl_torchrl.experiments.segway import best_fixed_gains

    J, k = best_fixed_gains({"horizon": 200}, iters=2, pop=16, elite=4)
    J_k, _, _ = _plain(tuple(k), 200)
    J_start, _, _ = _plain(K_GOOD, 200)
    assert math.isclose(J, J_k, rel_tol=1e-9) and J >= J_start
