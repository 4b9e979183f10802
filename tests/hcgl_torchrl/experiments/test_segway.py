"""The Segway experiment (thesis §4.3.2, Fig. 4.5): phi, R_L and the policies against hand-computed
values, the sign conventions on the environment, the graph acting like the flat policy, the
trainer's ``freeze`` option, and every pair / learner choice through train.run."""
import math
import sys
from pathlib import Path

import pytest
import torch
from hydra import compose, initialize_config_dir

from envs import SegwayEnv
from hcgl_torchrl.experiments.segway import (GainPolicy, LowReward, SegwayFlatPolicy, flat_agent, hcgl_agent,
                                             segway_errors, segway_low_reward)
from hcgl_torchrl.runtime.trainer import Trainer

ROOT = Path(__file__).resolve().parents[3]
# near the LQR gain of the linearised Segway (u = -1.80 s + 9.41 alpha + 1.44 d_alpha + 0.22 d_beta)
K_H, K_L = 0.19, (9.4, 1.44, 0.216)


def test_phi_drops_the_position_and_takes_the_angle_error():
    state = torch.tensor([[0.5, 0.3, -1.2, 2.0], [-1.0, -0.1, 0.0, 0.5]])
    setpoint = torch.tensor([[0.1], [-0.25]])
    e = segway_errors(state, setpoint)
    assert torch.allclose(e, torch.tensor([[0.2, -1.2, 2.0], [0.15, 0.0, 0.5]]))


def test_low_reward_quadratic_cost_by_hand():
    e = torch.tensor([[0.2, -1.2, 2.0], [0.0, 0.0, 0.0]], dtype=torch.float64)
    state = torch.tensor([[0.5, 0.3, -1.2, 2.0], [0.0, 0.0, 0.0, 0.0]], dtype=torch.float64)
    r = segway_low_reward(e, state)
    # -(3 * 0.04 + 0.1 * 1.44 + 0.1 * 4) = -0.664
    assert r.shape == (2, 1)
    assert torch.allclose(r, torch.tensor([[-0.664], [0.0]], dtype=torch.float64))


@pytest.mark.parametrize("state,fallen", [
    ([0.0, 1.6, 0.0, 0.0], True), ([0.0, -1.6, 0.0, 0.0], True),     # fall: |alpha| > pi / 2
    ([2.1, 0.0, 0.0, 0.0], True), ([-2.01, 0.1, 0.0, 0.0], True),    # out: |s| > 2
    ([1.99, 1.57, 5.0, -5.0], False), ([0.0, math.pi / 2, 0.0, 0.0], False),
])
def test_low_reward_fall_punishment(state, fallen):
    x = torch.tensor([state])
    e = torch.tensor([[0.1, 1.0, -1.0]])
    r = float(LowReward()(e, x))
    assert r == (-10000.0 if fallen else pytest.approx(-(3 * 0.01 + 0.1 + 0.1)))


def test_low_reward_fall_test_is_the_environments():
    """R_L punishes exactly the next states on which the environment terminates with -10000."""
    env = SegwayEnv([64], seed=3, start="random")
    gen = torch.Generator().manual_seed(0)
    x = env.reset()["observation"]
    R = LowReward()
    seen = 0
    for _ in range(40):
        u = 5 * (2 * torch.rand(64, 1, generator=gen) - 1)
        nxt, rew, term = env._dynamics(x, u)
        r_low = R(segway_errors(nxt, torch.zeros(64, 1)), nxt)
        assert torch.equal(r_low == -10000.0, term)
        assert torch.equal(rew == -10000.0, term)
        seen += int(term.sum())
        x = torch.where(term, env.reset()["observation"], nxt)
    assert seen > 10  # the random torques made it fall often


def test_gain_policy_sums_absolute_gains():
    p = GainPolicy(3)
    x = torch.tensor([[1.0, 2.0, 3.0]])
    theta = torch.tensor([[-2.0, 3.0, -0.5]])
    assert torch.allclose(p.act_with(x, theta), torch.tensor([[9.5]]))  # 2 + 6 + 1.5


def test_flat_policy_is_the_composition_by_hand():
    x = torch.tensor([[-1.0, 0.4, 0.1, -2.0]])
    theta = torch.tensor([[-0.2, 9.0, -1.5, 0.3]])
    # u = 9 (0.4 - 0.2 * (-1)) + 1.5 * 0.1 + 0.3 * (-2) = 5.4 + 0.15 - 0.6
    assert torch.allclose(SegwayFlatPolicy().act_with(x, theta), torch.tensor([[4.95]]))


def _rollout_flat(theta, T=1500, ref_sign=1.0):
    """J, L of the composed policy with fixed gains on the thesis start (direct env steps)."""
    env = SegwayEnv([1], dtype=torch.float64)
    x = env.reset()["observation"]
    th = torch.tensor([theta], dtype=torch.float64)
    pol = SegwayFlatPolicy()
    J, g = 0.0, 1.0
    for t in range(T):
        if ref_sign > 0:
            u = pol.act_with(x, th)
        else:  # alpha_ref = -|k_H| s: the other sign convention
            u = GainPolicy(3).act_with(segway_errors(x, -th[:, :1].abs() * x[:, :1]), th[:, 1:])
        x, r, term = env._dynamics(x, u)
        J += g * float(r)
        g *= env.gamma
        if bool(term):
            return J, t + 1
    return J, T


def test_sign_conventions_make_positive_gains_balance():
    """alpha_ref = |k_H| s and phi's error alpha - alpha_ref: positive gains near the LQR gain
    balance the Segway and bring it to s = 0 for the whole horizon; the other sign of the set-point
    drives it out of the field."""
    J, L = _rollout_flat((K_H, *K_L))
    assert L == 1500 and -1100 < J < -1000
    J0, L0 = _rollout_flat((0.0, *K_L))           # balancing only: no position control
    assert L0 == 1500 and J0 < J - 200
    _, L_bad = _rollout_flat((K_H, *K_L), T=300, ref_sign=-1.0)
    assert L_bad < 300
    _, L_init = _rollout_flat((0.02, 1.6, 1.6, 1.6), T=300)  # typical initial draws fall at once
    assert L_init < 20


def _set(dist, mu, std=0.0):
    R, P = dist.n_runs, dist.dim
    dist.set_params(torch.tensor([list(mu) + [std] * P] * R, dtype=torch.float64))


def test_graph_acts_like_the_flat_policy():
    """Fig. 4.5 with gains (k_H, k_L) and the flat policy with theta = (k_H, k_L) take the same
    actions on the same states, and both keep the Segway up."""
    env = SegwayEnv([2, 3], seed=0, start="random", dtype=torch.float64)
    g = hcgl_agent(runs=2, seed=1)
    pol = g.compile(env=env)
    _set(pol.block("C_H").policy.distribution, [K_H])
    _set(pol.block("C_L").policy.distribution, K_L)
    batch = pol.wrap_env(env).rollout(60, pol, break_when_any_done=False)
    flat = SegwayFlatPolicy().act_with(batch["observation"], torch.tensor([K_H, *K_L], dtype=torch.float64))
    assert torch.allclose(batch["action"], flat, atol=1e-9)  # (the env clips to [-5, 5] itself)
    assert not bool(batch["next", "done"].any())


def test_low_reward_reaches_c_l_with_the_fall_punishment():
    """C_L's induced rewards are R_L on the next state: the quadratic cost, and -10000 on the fall
    (at the terminal cycle); C_H's are the environment's rewards."""
    env = SegwayEnv([1, 2], seed=0, dtype=torch.float64)
    pol = hcgl_agent(runs=1, seed=1).compile(env=env)
    _set(pol.block("C_H").policy.distribution, [0.0])
    _set(pol.block("C_L").policy.distribution, [0.5, 0.5, 0.5])   # too weak: it falls
    batch = pol.wrap_env(env).rollout(40, pol, break_when_any_done=False)
    data = pol.induced(batch)
    low, high = data["C_L"].transitions, data["C_H"].transitions
    assert bool((low["reward"] == -10000.0).any()) and bool((high["reward"] == -10000.0).any())
    assert torch.equal(low["reward"] == -10000.0, high["reward"] == -10000.0)
    ok = low["reward"][:, 0] != -10000.0
    e_next = low["next_state"][ok]
    assert torch.allclose(low["reward"][ok], -(e_next ** 2 * torch.tensor([3.0, 0.1, 0.1], dtype=torch.float64))
                          .sum(-1, keepdim=True))


def test_freeze_keeps_the_high_level_for_the_first_epochs():
    env = SegwayEnv([2, 4], seed=0)
    g = hcgl_agent(runs=2, seed=1, high={"fit_every": 2}, low={"fit_every": 2})
    agent = g.compile(env=env)
    tr = Trainer(env, agent, train_episodes=4, eval_episodes=2, freeze={"C_H": 2})
    hd, ld = agent.block("C_H").policy.distribution, agent.block("C_L").policy.distribution
    h0, l0 = hd.get_params().clone(), ld.get_params().clone()
    for epoch in (1, 2):
        res = tr.train_epoch(epoch)
        assert "C_H" not in res.learner_stats and "C_L" in res.learner_stats
        assert torch.equal(hd.get_params(), h0)
        assert agent.block("C_H").frozen is False   # restored after the phase
    assert not torch.equal(ld.get_params(), l0)
    res = tr.train_epoch(3)
    assert "C_H" in res.learner_stats and not torch.equal(hd.get_params(), h0)


def test_freeze_keeps_a_block_built_frozen_and_checks_names():
    env = SegwayEnv([1, 2], seed=0)
    agent = hcgl_agent(runs=1, seed=1, high={"fit_every": 1}).compile(env=env)
    agent.block("C_H").frozen = True
    tr = Trainer(env, agent, train_episodes=2, eval_episodes=1, freeze={"C_H": 1})
    h0 = agent.block("C_H").policy.distribution.get_params().clone()
    tr.train_epoch(1)
    tr.train_epoch(2)
    assert agent.block("C_H").frozen is True
    assert torch.equal(agent.block("C_H").policy.distribution.get_params(), h0)
    with pytest.raises(ValueError, match="freeze names 'C_X', which is not a control block.*'C_H', 'C_L'"):
        Trainer(env, agent, train_episodes=2, eval_episodes=1, freeze={"C_X": 1})
    with pytest.raises(ValueError, match=r"freeze\['C_H'\] must be an int >= 0"):
        Trainer(env, agent, train_episodes=2, eval_episodes=1, freeze={"C_H": -1})


def test_unknown_learner_is_named():
    with pytest.raises(ValueError, match=r"`agent\.high\.learner` = 'pgpe' is not allowed: expected one of rwr, reps"):
        hcgl_agent(runs=1, high={"learner": "pgpe"})
    with pytest.raises(ValueError, match="segway flat: learner must be one of"):
        flat_agent(runs=1, learner="gpomdp")


def _cfg(overrides):
    with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base="1.3"):
        return compose(config_name="config", overrides=overrides)


@pytest.mark.parametrize("overrides,exp,high,low", [
    (["+exp=segway"], "segway_rwr_rwr", "RWR", "RWR"),
    (["+exp=segway", "pair=reps_rwr"], "segway_reps_rwr", "REPS", "RWR"),
    (["+exp=segway_flat"], "segway_flat_rwr", "RWR", None),
    (["+exp=segway_flat", "learner=reps"], "segway_flat_reps", "REPS", None),
])
def test_every_segway_choice_runs_one_tiny_epoch(overrides, exp, high, low, tmp_path):
    sys.path.insert(0, str(ROOT))
    import train

    cfg = _cfg([*overrides, "runs=2", "envs_per_run=2", "trainer.epochs=1", "trainer.train_episodes=2",
                "trainer.eval_episodes=2", "progress=false"])
    assert cfg.name == exp
    env, agent = train.build(cfg)
    if low is None:
        assert type(agent.block("C").learner).__name__ == high and cfg.agent.sigma == 2.0
    else:
        assert type(agent.block("C_H").learner).__name__ == high
        assert type(agent.block("C_L").learner).__name__ == low
        assert dict(cfg.trainer.freeze) == {"C_H": 2}
        assert float(agent.block("C_H").policy.distribution.std().max()) == pytest.approx(0.02)
        assert float(agent.block("C_L").policy.distribution.std().max()) == pytest.approx(2.0)
    s = train.run(cfg, tmp_path)
    assert s["name"] == exp and s["epochs"] == 1 and (tmp_path / "graph.mmd").exists()


def test_fresh_env_evaluation_takes_each_envs_first_episode():
    """runtime.evaluate's first-episode protocol (docs/segway.md's unbiased J and true L) on the
    Segway agent: with fixed gains every episode is the same, so each run's J and L equal the direct
    rollout's; with gains that fall, L is the fall step of the direct rollout."""
    from hcgl_torchrl.runtime.evaluate import evaluate_state

    for theta, horizon in (((K_H, *K_L), 60), ((0.0, 0.5, 0.5, 0.5), 1500)):
        env = SegwayEnv([2, 3], seed=0, dtype=torch.float64, horizon=horizon)
        agent = hcgl_agent(runs=2, seed=1).compile(env=env)
        _set(agent.block("C_H").policy.distribution, theta[:1])
        _set(agent.block("C_L").policy.distribution, theta[1:])
        runs = evaluate_state({"agent": agent, "env": env, "epoch": 0}, fresh_envs=4)
        J_ref, L_ref = _rollout_flat(theta, T=horizon)
        assert [r["episodes"] for r in runs] == [4, 4]
        assert all(math.isclose(r["J"], J_ref, rel_tol=1e-9) for r in runs)
        assert all(r["L"] == L_ref for r in runs)
