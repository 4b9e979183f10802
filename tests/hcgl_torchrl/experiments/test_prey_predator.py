"""The prey-predator graph of thesis Fig. 4.7: phi2's set-points, e and R_L against hand-computed
values, the follow-the-prey baseline, the graph's timing (hold, decisions, mean reward) on a rollout,
both DQN variants learning inside the graph, and the Hydra configs."""
import math
from pathlib import Path

import pytest
import torch
from hydra import compose, initialize_config_dir
from hydra.utils import instantiate

from envs import PreyPredatorEnv
from hcgl_torchrl.experiments.prey_predator import (GO_TO_PREY, FollowPrey, follow_agent, hcgl_agent, low_reward,
                                                    positions, setpoint, target_errors)

ROOT = Path(__file__).resolve().parents[3]
H = math.sqrt(0.5)
out = lambda b: ("hcgl", b, "out")  # noqa: E731


def test_positions():
    s = torch.tensor([[1.0, 2.0, 0.3, -4.0, 5.0, -1.0]])
    assert positions(s).tolist() == [[1.0, 2.0, -4.0, 5.0]]


def test_setpoints_by_hand():
    held = torch.tensor([[1.0, 2.0, 9.0, 9.0]]).expand(9, 4)      # predator (1, 2) latched; prey part unused
    now = torch.tensor([[-7.0, -7.0, -3.0, 4.5]]).expand(9, 4)    # the prey is at (-3, 4.5) now
    a = torch.arange(9.0).unsqueeze(-1)
    expected = torch.tensor([
        [0.0, 2.0],            # 0: -pi      -> -x
        [1 - H, 2 - H],        # 1: -3pi/4
        [1.0, 1.0],            # 2: -pi/2    -> -y
        [1 + H, 2 - H],        # 3: -pi/4
        [2.0, 2.0],            # 4: 0        -> +x
        [1 + H, 2 + H],        # 5: pi/4
        [1.0, 3.0],            # 6: pi/2     -> +y
        [1 - H, 2 + H],        # 7: 3pi/4
        [-3.0, 4.5],           # 8: go to the prey (its current position)
    ])
    torch.testing.assert_close(setpoint(a, held, now), expected, atol=1e-6, rtol=0)
    # every set-point lies 1 m from the held position
    d = (setpoint(a[:8], held[:8], now[:8]) - held[:8, :2]).norm(dim=-1)
    torch.testing.assert_close(d, torch.ones(8))
    # float indices from the block output are rounded
    torch.testing.assert_close(setpoint(torch.tensor([[3.9999]]), held[:1], now[:1]), expected[4:5], atol=1e-6, rtol=0)


def test_target_errors_and_low_reward_by_hand():
    state = torch.tensor([[0.0, 0.0, 0.0, 9, 9, 9],        # heading +x, target at (1, 1): error pi/4
                          [0.0, 0.0, 3.0, 9, 9, 9],        # heading 3 rad, target at (-1, -0.1): wraps
                          [2.0, -1.0, -math.pi / 2, 9, 9, 9]])  # heading -y, target straight ahead
    target = torch.tensor([[1.0, 1.0], [-1.0, -0.1], [2.0, -4.0]])
    e = target_errors(state, target)
    expected = torch.tensor([[math.pi / 4, math.sqrt(2)],
                             [math.atan2(-0.1, -1.0) - 3.0 + 2 * math.pi, math.sqrt(1.01)],
                             [0.0, 3.0]])
    torch.testing.assert_close(e, expected, atol=1e-6, rtol=0)
    assert -math.pi <= float(e[1, 0]) < math.pi
    torch.testing.assert_close(low_reward(e), torch.cos(expected[:, :1]) - expected[:, 1:])
    torch.testing.assert_close(low_reward(torch.tensor([[0.0, 0.0]])), torch.tensor([[1.0]]))


def test_follow_policy_is_the_go_to_prey_action():
    x = torch.randn(3, 5, 4)
    a = FollowPrey()(x)
    assert a.shape == (3, 5, 1) and bool((a == GO_TO_PREY).all()) and GO_TO_PREY == 8


def _rollout(graph, R=2, E=3, T=60, seed=0):
    env = PreyPredatorEnv([R, E], seed=seed)
    pol = graph.compile(env=env)
    batch = pol.wrap_env(env).rollout(T, pol, break_when_any_done=False)
    return pol, batch


def test_follow_baseline_targets_the_prey_every_cycle():
    pol, b = _rollout(follow_agent(2, seed=1))
    assert bool((b[out("C_H")] == GO_TO_PREY).all())
    torch.testing.assert_close(b[out("phi2")], b["observation"][..., 3:5])
    assert pol.block("C_H").learner is None


def test_graph_timing_hold_and_mean_reward():
    """C_H decides at the first state and every 11 cycles (C_L's induced episodes are 10
    transitions; its alarm is read one cycle later); H latches the predator position exactly then;
    phi2 is that position plus the chosen offset; at a decision R_bar is the mean of the environment
    rewards received since the previous decision."""
    torch.manual_seed(0)
    pol, b = _rollout(hcgl_agent(2, seed=3, high={"initial_size": 10_000}), T=60)
    dec = b[("hcgl", "C_H", "decision")][..., 0]
    assert not b["next", "done"].any()                          # 60 steps, no episode ended
    expected = torch.zeros(60, dtype=torch.bool)
    expected[::11] = True
    assert bool((dec == expected).all())
    pos = b["observation"][..., 0:2]
    held = b[out("H")][..., 0:2]
    for t in range(60):
        k = (t // 11) * 11
        torch.testing.assert_close(held[:, :, t], pos[:, :, k])
    a = b[out("C_H")]
    for k in range(0, 60, 11):   # C_H's output is constant between decisions
        assert bool((a[:, :, k:k + 11] == a[:, :, k:k + 1]).all())
    theta = 2 * math.pi / 8 * a - math.pi
    around = held + torch.cat([torch.cos(theta), torch.sin(theta)], -1)
    prey = b["observation"][..., 3:5]
    torch.testing.assert_close(b[out("phi2")], torch.where(a == 8, prey, around))
    r = b["next", "reward"][..., 0]
    rbar = b[out("R_bar")][..., 0]
    for k in range(11, 60, 11):
        torch.testing.assert_close(rbar[:, :, k], r[:, :, k - 11:k].mean(-1))
    # the action is C_L's [v, omega]; e and R_L follow from the state and phi2
    torch.testing.assert_close(b["action"], b[out("C_L")])
    torch.testing.assert_close(b[out("e")], target_errors(b["observation"], b[out("phi2")]))


@pytest.mark.parametrize("double", [False, True])
def test_dqn_and_gpomdp_learn_inside_the_graph(double):
    R = 2
    g = hcgl_agent(R, seed=5, high={"double": double, "initial_size": 20, "batch_size": 8, "hidden": [16],
                                    "decisions_per_update": 1})
    env = PreyPredatorEnv([R, 4], seed=2)
    pol = g.compile(env=env)
    dqn = pol.block("C_H").learner
    assert dqn.loss_module.double_dqn is double
    assert dqn.cfg.gamma == pytest.approx(0.99 ** 10) and dqn.cfg.target == "mdp" and dqn.n_actions == 9
    tenv = pol.wrap_env(env)
    td = tenv.reset()
    s1 = pol.learn(b1 := tenv.rollout(80, pol, auto_reset=False, tensordict=td, break_when_any_done=False))
    assert s1["C_H"]["buffer_min"] >= 20 and dqn.warm
    assert (s1["C_L"]["updates"] > 0).all()
    before = dqn.n_updates
    b2 = tenv.rollout(60, pol, auto_reset=False, tensordict=b1[..., -1]["next"].exclude("reward"),
                      break_when_any_done=False)
    s2 = pol.learn(b2)
    assert s2["C_H"]["updates"] > before          # one gradient step per (mean) new decision once warm
    assert 0 < s2["C_H"]["exploration"] < 1         # tau(t) = t^(-1/5) after > 1 decision per run
    torch.testing.assert_close(dqn.exploration.value(), dqn.exploration.t.double().clamp(min=1).pow(-0.2).to(
        dqn.exploration.value().dtype))


def test_faithful_schedule_is_one_update_per_decision():
    R = 1
    g = hcgl_agent(R, seed=5, high={"initial_size": 5, "batch_size": 4, "hidden": [8], "decisions_per_update": 1})
    env = PreyPredatorEnv([R, 3], seed=4)
    pol = g.compile(env=env)
    dqn = pol.block("C_H").learner
    tenv = pol.wrap_env(env)
    b1 = tenv.rollout(40, pol, break_when_any_done=False)
    pol.learn(b1)
    n0, c0 = dqn.n_updates, int(dqn.buffer.counts.sum())
    b2 = tenv.rollout(40, pol, auto_reset=False, tensordict=b1[..., -1]["next"].exclude("reward"),
                      break_when_any_done=False)
    pol.learn(b2)
    assert dqn.n_updates - n0 == int(dqn.buffer.counts.sum()) - c0 > 0


def _cfg(overrides):
    with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base="1.3"):
        return compose(config_name="config", overrides=overrides)


@pytest.mark.parametrize("high,double", [("dqn", False), ("ddqn", True)])
def test_configs(high, double):
    cfg = _cfg(["+exp=prey_predator", f"high={high}", "runs=2"])
    assert cfg.name == f"prey_predator_{high}" and cfg.high.double is double
    assert (cfg.trainer.epochs, cfg.trainer.train_episodes, cfg.trainer.eval_episodes) == (50, 1000, 500)
    assert cfg.threads == 2                             # C_H's products on both cores (the 60-minute run)
    g = instantiate(cfg.agent, runs=2, seed=1, _convert_="all")
    dqn = g.blocks["C_H"].learner
    assert dqn.cfg.double is double and dqn.cfg.batch_size == 500 and dqn.cfg.initial_size == 5000
    assert dqn.cfg.max_size == 100_000 and dqn.cfg.target_update == 200 and dqn.cfg.hidden == (300, 300)
    assert dqn.cfg.optimizer == "rmsprop" and dqn.cfg.lr == 1e-3 and dqn.cfg.loss_function == "smooth_l1"
    assert dqn.cfg.decisions_per_update == 10          # the cheaper default schedule (docs/prey_predator.md)
    faithful = _cfg(["+exp=prey_predator", f"high={high}", "high.decisions_per_update=1"])
    assert instantiate(faithful.agent, runs=1, seed=0, _convert_="all").blocks["C_H"].learner.cfg.decisions_per_update == 1
    low = g.blocks["C_L"]
    assert low.horizon == 10 and low.learner.n_episodes == 10 and low.policy.n_features == 121
    # the original's std 0.1 and step 2e-4 per 0.1 s step, in m/s: 1.0 and 2e-4 / 0.1^2
    torch.testing.assert_close(low.policy.sigma, torch.full((2, 2), 1.0, dtype=torch.float64))
    assert low.learner.step.eps == pytest.approx(2e-2)
    assert "prey_policy" not in cfg.env and instantiate(cfg.env, batch_size=[1]).params.prey_policy == "orig"
    # the original's Fourier normalisation by default, the thesis's on request
    torch.testing.assert_close(low.policy.features.low, torch.tensor([0.0, -math.pi], dtype=torch.float64))
    thesis = _cfg(["+exp=prey_predator", "agent.low.fourier_bounds=thesis"])
    basis = instantiate(thesis.agent, runs=1, seed=0, _convert_="all").blocks["C_L"].policy.features
    torch.testing.assert_close(basis.low, torch.tensor([-math.pi, 0.0], dtype=torch.float64))
    fixed = _cfg(["+exp=prey_predator", "agent.low.learn_std=false", "agent.low.sigma=0.1"])
    pol = instantiate(fixed.agent, runs=1, seed=0, _convert_="all").blocks["C_L"].policy
    assert [n for n, _ in pol.named_parameters()] == ["W"]          # only the mean is learned
    torch.testing.assert_close(pol.std(), torch.full((1, 1, 2), 0.1, dtype=torch.float64))
    fol = _cfg(["+exp=prey_predator_follow"])
    fol_agent = instantiate(fol.agent, runs=1, seed=0, _convert_="all")
    assert isinstance(fol_agent.blocks["C_H"].policy, FollowPrey)
    torch.testing.assert_close(fol_agent.blocks["C_L"].policy.sigma, torch.full((1, 2), 1.0, dtype=torch.float64))
    assert instantiate(fol.env, batch_size=[1]).params.prey_policy == "orig"


def test_fourier_bounds_thesis_and_orig_by_hand():
    # C_L's features of e = (heading error, distance) = (pi/2, 2): the feature of frequency c is
    # cos(pi c . x_norm). thesis: x_norm = ((pi/2 + pi) / 2pi, 2 / rho_max) = (0.75, 2 / rho_max);
    # orig: heading error normalised with the distance's range and vice versa,
    # x_norm = (pi/2 / rho_max, (2 + pi) / 2pi).
    rho_max = math.hypot(10.0, 10.0)
    e = torch.tensor([[math.pi / 2, 2.0]], dtype=torch.float64)
    by_c = {}
    for bounds in ("thesis", "orig"):
        basis = hcgl_agent(1, seed=0, low={"fourier_bounds": bounds}).blocks["C_L"].policy.features
        c = basis.frequencies.tolist()
        by_c[bounds] = {tuple(f): v for f, v in zip(c, basis(e)[0].tolist())}
    assert by_c["thesis"][(1, 0)] == pytest.approx(math.cos(0.75 * math.pi))
    assert by_c["thesis"][(0, 3)] == pytest.approx(math.cos(3 * math.pi * 2 / rho_max))
    assert by_c["orig"][(1, 0)] == pytest.approx(math.cos(math.pi * (math.pi / 2) / rho_max))
    assert by_c["orig"][(2, 1)] == pytest.approx(math.cos(2 * math.pi * (math.pi / 2) / rho_max
                                                          + math.pi * (2 + math.pi) / (2 * math.pi)))
    with pytest.raises(ValueError, match="fourier_bounds"):
        hcgl_agent(1, low={"fourier_bounds": "swapped"})
    with pytest.raises(ValueError, match="learn_std"):
        hcgl_agent(1, low={"learn_std": "no"})
