"""The Ghavamzadeh graph of thesis Fig. 4.3 (§4.3.1): the roto-translation for all 8 directions, the
direction -> subtask map, the low-level reward / termination and the gate bonus against values worked
out by hand, a hand trace of the selector / hold / alarm wiring on the ship, and the Hydra configs."""
import math
from pathlib import Path

import pytest
import torch
from hydra import compose, initialize_config_dir
from hydra.utils import instantiate

from envs import ShipSteeringEnv
from hcgl_torchrl.experiments.ghavamzadeh import (DIAGONAL, STRAIGHT, _absorbing, gate_bonus, ghavamzadeh_agent,
                                                  ghavamzadeh_graph, low_reward, rototranslate, subtask_of)

ROOT = Path(__file__).resolve().parents[3]
PI = math.pi
S2 = math.sqrt(0.5)


# ---------------------------------------------------------------------------- roto-translation
# start (500, 500); the ship at (510, 520) -- dx = 10, dy = 20 -- heading 0.3, turning rate 0.05.
# Direction d points at the world angle d pi/4 from +x (0 E, 1 NE, 2 N, 3 NW, 4 W, 5 SW, 6 S, 7 SE);
# the frame turns by beta = floor(d/2) pi/2 and puts the start at (40, 75) (straight, even d) or
# (40, 40) (diagonal, odd d):  x' = c_x + cos b dx + sin b dy,  y' = c_y - sin b dx + cos b dy,
# theta' = wrap(theta + beta).
ROTO = [
    # d   x'    y'    theta'
    (0, 50.0, 95.0, 0.3),               # b = 0:      (40 + 10, 75 + 20)
    (1, 50.0, 60.0, 0.3),               # b = 0:      (40 + 10, 40 + 20)
    (2, 60.0, 65.0, 0.3 + PI / 2),      # b = pi/2:   (40 + 20, 75 - 10)
    (3, 60.0, 30.0, 0.3 + PI / 2),      # b = pi/2:   (40 + 20, 40 - 10)
    (4, 30.0, 55.0, 0.3 - PI),          # b = pi:     (40 - 10, 75 - 20); 0.3 + pi wraps to 0.3 - pi
    (5, 30.0, 20.0, 0.3 - PI),          # b = pi:     (40 - 10, 40 - 20)
    (6, 20.0, 85.0, 0.3 - PI / 2),      # b = 3pi/2:  (40 - 20, 75 + 10); 0.3 + 3pi/2 wraps to 0.3 - pi/2
    (7, 20.0, 50.0, 0.3 - PI / 2),      # b = 3pi/2:  (40 - 20, 40 + 10)
]


@pytest.mark.parametrize("d,x,y,th", ROTO)
def test_rototranslation_by_hand(d, x, y, th):
    state = torch.tensor([[510.0, 520.0, 0.3, 0.05]], dtype=torch.float64)
    start = torch.tensor([[500.0, 500.0, -2.0, 0.1]], dtype=torch.float64)   # only the position is used
    out = rototranslate(state, start, torch.tensor([[float(d)]], dtype=torch.float64))
    torch.testing.assert_close(out, torch.tensor([[x, y, th, 0.05]], dtype=torch.float64))


# Moving 10 m along direction d with the matching heading (theta from +y towards +x: east is pi/2,
# north 0, north-east pi/4, ...) lands on the subtask's own direction: straight -> (50, 75) heading
# east (pi/2), diagonal -> (40 + 10 / sqrt 2, 40 + 10 / sqrt 2) heading north-east (pi/4).
MOVES = [
    (0, (10.0, 0.0), PI / 2), (1, (10 * S2, 10 * S2), PI / 4), (2, (0.0, 10.0), 0.0), (3, (-10 * S2, 10 * S2), -PI / 4),
    (4, (-10.0, 0.0), -PI / 2), (5, (-10 * S2, -10 * S2), -3 * PI / 4), (6, (0.0, -10.0), PI),
    (7, (10 * S2, -10 * S2), 3 * PI / 4),
]


@pytest.mark.parametrize("d,move,heading", MOVES)
def test_every_direction_maps_onto_its_subtask(d, move, heading):
    start = torch.tensor([[300.0, 700.0, 0.0, 0.0]], dtype=torch.float64)
    state = torch.tensor([[300.0 + move[0], 700.0 + move[1], heading, 0.0]], dtype=torch.float64)
    out = rototranslate(state, start, torch.tensor([[float(d)]], dtype=torch.float64))[0]
    if d % 2 == 0:
        want = [50.0, 75.0, PI / 2]
    else:
        want = [40.0 + 10 * S2, 40.0 + 10 * S2, PI / 4]
    torch.testing.assert_close(out[:3], torch.tensor(want, dtype=torch.float64), atol=1e-9, rtol=0)
    # the start itself maps to the subtask's start
    st = rototranslate(start, start, torch.tensor([[float(d)]], dtype=torch.float64))[0, :2]
    assert st.tolist() == ([40.0, 75.0] if d % 2 == 0 else [40.0, 40.0])


def test_rototranslation_is_batched_and_checks_directions():
    state = torch.tensor([[510.0, 520.0, 0.3, 0.05]], dtype=torch.float64).expand(2, 4, 4)
    start = torch.full((2, 4, 4), 500.0, dtype=torch.float64)
    d = torch.arange(8.0, dtype=torch.float64).reshape(2, 4, 1)
    out = rototranslate(state, start, d)
    want = torch.tensor([[x, y] for _, x, y, _ in ROTO], dtype=torch.float64).reshape(2, 4, 2)
    torch.testing.assert_close(out[..., :2], want)
    with pytest.raises(ValueError, match="directions must lie in 0..7"):
        rototranslate(state[:1, :1], start[:1, :1], torch.tensor([[[8.0]]], dtype=torch.float64))


def test_direction_to_subtask():
    d = torch.arange(8.0).unsqueeze(-1)
    assert subtask_of(d).squeeze(-1).tolist() == [0, 1, 0, 1, 0, 1, 0, 1]
    with pytest.raises(ValueError, match="directions must lie in 0..7"):
        subtask_of(torch.tensor([[-1.0]]))


# ---------------------------------------------------------------------------- low-level reward
def _extra(dtheta):
    return math.exp(-dtheta ** 2 / (PI / 6) ** 2) - 1


LOW = [
    # subtask, (x', y', theta'), reward, ends
    (STRAIGHT, (40.0, 75.0, PI / 2), 0.0, False),                   # heading straight at (140, 75)
    (STRAIGHT, (40.0, 75.0, 0.0), _extra(PI / 2), False),           # heading north: 90 degrees off
    (STRAIGHT, (40.0, 75.0, PI / 6), math.exp(-4) - 1, False),      # 60 degrees off: exp(-(2)^2) - 1
    (STRAIGHT, (135.0, 75.0, PI / 2), 100.0, True),                 # 5 m from the goal
    (STRAIGHT, (140.0, 84.0, PI), 100.0, True),                    # 9 m above the goal, heading south at it
    (STRAIGHT, (140.0, 86.0, PI), _extra(0.0), False),              # 11 m: not yet
    (STRAIGHT, (-0.5, 75.0, PI / 2), -100.0, True),                 # left the square (x < 0)
    (STRAIGHT, (150.0, 75.0, -PI / 2), 0.0, False),                 # on the border: inside; heading at the goal
    (STRAIGHT, (151.0, 75.0, PI / 2), -100.0 + _extra(-PI), True),  # out; the goal is behind (180 degrees)
    (DIAGONAL, (40.0, 40.0, PI / 4), 0.0, False),                   # heading at (140, 140)
    (DIAGONAL, (135.0, 135.0, PI / 4), 100.0, True),                # 7.07 m from the goal
    (DIAGONAL, (140.0, 75.0, 0.0), 0.0, False),                     # straight's goal: 65 m off; heading north at it
    (DIAGONAL, (151.0, 151.0, PI / 4), -100.0 + _extra(PI), True),   # out; the goal (15.6 m) is behind
]


@pytest.mark.parametrize("subtask,s,r,ends", LOW)
def test_low_level_reward_and_termination_by_hand(subtask, s, r, ends):
    x = torch.tensor([[*s, 0.0]], dtype=torch.float64)
    got = low_reward(x, torch.tensor([[float(subtask)]], dtype=torch.float64))
    assert got.shape == (1, 1)
    assert float(got) == pytest.approx(r, abs=1e-9)
    assert bool(_absorbing(subtask)(x)) is ends


def test_subtask_ends_only_on_its_own_goal():
    at_straight_goal = torch.tensor([[140.0, 75.0, 0.0, 0.0]], dtype=torch.float64)
    at_diag_goal = torch.tensor([[140.0, 140.0, 0.0, 0.0]], dtype=torch.float64)
    assert bool(_absorbing(STRAIGHT)(at_straight_goal)) and not bool(_absorbing(DIAGONAL)(at_straight_goal))
    assert bool(_absorbing(DIAGONAL)(at_diag_goal)) and not bool(_absorbing(STRAIGHT)(at_diag_goal))


def test_gate_bonus():
    r = torch.tensor([[-1.0], [0.0], [-100.0]], dtype=torch.float64)
    assert gate_bonus(r).squeeze(-1).tolist() == [0.0, 100.0, 0.0]


# ---------------------------------------------------------------------------- wiring: hand trace
def _trace(td, key):
    return td[key][0, :, 0].tolist()


def test_selector_hold_and_alarms_hand_trace():
    """The ship starts at (500, 500) heading pi/3 with rudder 0, so it moves on a straight line by
    (a, b) = 1.8 (sin 60, cos 60) = (1.5588, 0.9) m per step.  C_H (fixed) picks direction 0 (east,
    straight) in tiles with index < 220 and 1 (north-east, diagonal) elsewhere; the start is tile
    (10, 10) = 210.

    * t = 0: C_H decides 0; H holds (500, 500); Gamma = (40, 75, pi/3, 0); C_plus runs.
    * straight frame: (x', y') = (40 + a t, 75 + b t); the goal (140, 75) is never within 10 m (the
      closest is 50 m); x' > 150 first at t = 71 (150.68; t = 70: 149.12): C_plus's episode ends there,
      it raises its alarm at t = 71.
    * t = 72: C_H, H and R_plus receive it.  The ship is at (612.2, 564.8), tile (12, 11) = 251, so C_H
      picks 1; S = 1 selects C_cross, which starts at Gamma = (40, 40, pi/3, 0).  R_plus holds the 72
      step rewards -1 of t = 1..72: C_H's first reward is -72 (+ 0 from R_H).
    * diagonal frame: (40 + a k, 40 + b k), k = t - 72; the goal (140, 140) is never within 10 m (36.6 m
      at best); x' > 150 at k = 71 (t = 143): alarm; C_H decides again at t = 144 (tile (14, 12) = 292,
      direction 1: the same chain stays selected, C_cross starts a new episode).
    """
    env = ShipSteeringEnv([1], preset="big", start="fixed", start_state=(500.0, 500.0, PI / 3, 0.0))
    zero = lambda s: torch.zeros_like(s[..., :1])  # noqa: E731
    high = lambda idx: (idx >= 220).to(idx.dtype)  # noqa: E731
    pol = ghavamzadeh_graph(high, zero, zero, low_horizon=None).compile(env=env)
    td = pol.wrap_env(env).rollout(150, pol)[0]   # run 0 of the [1, E] mapping of the [E] env
    a, b = 1.8 * math.sin(PI / 3), 1.8 * math.cos(PI / 3)
    t = torch.arange(150, dtype=torch.float64)
    torch.testing.assert_close(td["observation"][0, :, 0], 500 + a * t)

    dec = [float(i in (0, 72, 144)) for i in range(150)]
    assert _trace(td, ("hcgl", "C_H", "decision")) == dec
    assert _trace(td, ("hcgl", "C_H", "out")) == [0.0] * 72 + [1.0] * 78
    assert _trace(td, ("hcgl", "S", "out")) == [0.0] * 72 + [1.0] * 78
    assert _trace(td, ("hcgl", "phi", "out"))[0] == 210 and _trace(td, ("hcgl", "phi", "out"))[72] == 251
    assert _trace(td, ("hcgl", "phi", "out"))[144] == 292
    assert _trace(td, ("hcgl", "C_plus", "decision")) == [1.0] * 72 + [0.0] * 78
    assert _trace(td, ("hcgl", "C_cross", "decision")) == [0.0] * 72 + [1.0] * 78
    alarm_plus = _trace(td, ("next", "hcgl", "C_plus", "alarm"))
    alarm_cross = _trace(td, ("next", "hcgl", "C_cross", "alarm"))
    assert [i for i, v in enumerate(alarm_plus) if v] == [71]
    assert [i for i, v in enumerate(alarm_cross) if v] == [143]
    # C_cross's step counter restarts at its own next decision (t = 144) although its chain stays selected
    n_cross = _trace(td, ("next", "hcgl", "C_cross", "state", "n"))
    assert n_cross[72] == 1 and n_cross[143] == 0 and n_cross[144] == 1
    # the hold keeps the subtask's start position
    hx = _trace(td, ("hcgl", "H", "out"))
    assert hx[:72] == [500.0] * 72
    assert hx[72:144] == pytest.approx([500 + 72 * a] * 72) and hx[144:] == pytest.approx([500 + 144 * a] * 6)
    g = td["hcgl", "Gamma", "out"][0]
    torch.testing.assert_close(g[0], torch.tensor([40.0, 75.0, PI / 3, 0.0], dtype=torch.float64))
    torch.testing.assert_close(g[72], torch.tensor([40.0, 40.0, PI / 3, 0.0], dtype=torch.float64))
    torch.testing.assert_close(g[71, :2], torch.tensor([40 + 71 * a, 75 + 71 * b], dtype=torch.float64))
    torch.testing.assert_close(g[143, :2], torch.tensor([40 + 71 * a, 40 + 71 * b], dtype=torch.float64))
    # the selector forwards the active chain's action (both 0 here) and C_H's reward
    assert _trace(td, ("hcgl", "R_plus", "out"))[72] == -72.0 and _trace(td, ("hcgl", "R_high", "out"))[72] == -72.0
    assert _trace(td, ("hcgl", "R_plus", "out"))[144] == -72.0
    ind = pol.induced(td)["C_H"].transitions
    assert ind["reward"].reshape(-1)[:2].tolist() == [-72.0, -72.0]
    assert ind["n_steps"].reshape(-1)[:2].tolist() == [72, 72]
    # R_L at the step C_plus leaves its square: -100 + exp(-dtheta^2/(pi/6)^2) - 1 towards (140, 75)
    xs, ys = 40 + 71 * a, 75 + 71 * b
    dth = math.atan2(140 - xs, 75 - ys) - PI / 3
    dth = (dth + PI) % (2 * PI) - PI
    assert _trace(td, ("hcgl", "R_L", "out"))[71] == pytest.approx(-100 + _extra(dth))


def test_chains_drive_the_action():
    """Straight chain outputs +0.1, diagonal -0.2: the applied action follows S(C_H)."""
    env = ShipSteeringEnv([1], preset="big", start="fixed", start_state=(500.0, 500.0, PI / 3, 0.0))
    plus = lambda s: torch.full_like(s[..., :1], 0.1)  # noqa: E731
    cross = lambda s: torch.full_like(s[..., :1], -0.2)  # noqa: E731
    for d, u in ((0.0, 0.1), (3.0, -0.2), (6.0, 0.1), (7.0, -0.2)):
        pol = ghavamzadeh_graph(lambda idx, d=d: torch.full_like(idx, d), plus, cross).compile(env=env)
        td = pol.wrap_env(env).rollout(5, pol)[0]   # run 0 of the [1, E] mapping of the [E] env
        assert td["action"][0, :, 0].tolist() == pytest.approx([u] * 5)


# ---------------------------------------------------------------------------- configs
def _cfg(exp, *over):
    with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base="1.3"):
        return compose(config_name="config", overrides=[f"+exp={exp}", *over])


def test_ghavamzadeh_config_matches_the_thesis():
    exp = "ship_steering_big_ghavamzadeh"
    cfg = _cfg(exp, "runs=2", "envs_per_run=3")
    assert cfg.env.preset == "big" and cfg.trainer.epochs == 50
    assert (cfg.trainer.train_episodes, cfg.trainer.eval_episodes, cfg.envs_per_run) == (800, 50, 3)
    # the thesis's 50 evaluation episodes, one per environment with the default 50 per run
    assert _cfg(exp, "runs=2").envs_per_run == 50
    h, lo = cfg.agent.high, cfg.agent.low
    assert (h.n_tiles, h.gamma, h.lam, h.lr, h.epsilon, h.epsilon_delay, h.epsilon_factor, h.epsilon_every) == \
        (20, 0.99, 0.9, 0.08, 0.1, 3200, 1.01, 50)
    assert (lo.sigma, lo.lr, lo.fit_every, lo.n_tilings, list(lo.n_tiles)) == (0.03, 0.08, 50, 3, [5, 5, 10])
    agent = instantiate(cfg.agent, runs=2, seed=1, _convert_="all")
    q = agent.blocks["C_H"].learner
    assert q.n_envs == 3 and q.n_features == 400 and q.n_actions == 8
    # epsilon 0.1 for 3200 episodes, then / 1.01 every 50
    sched = q.exploration.schedule
    assert sched(torch.tensor([3249, 3250, 3300])).tolist() == pytest.approx([0.1, 0.1 / 1.01, 0.1 / 1.01 ** 2])
    pl = agent.blocks["C_plus"].policy
    assert pl.n_features == 3 * 5 * 5 * 10 and pl.std().flatten().tolist() == pytest.approx([0.03] * 2)
    with pytest.raises(ValueError, match=r"`agent\.high\.lamda` is unknown: did you mean `lam`"):
        ghavamzadeh_agent(high={"lamda": 0.9})
    with pytest.raises(ValueError, match="n_envs must be a positive int"):
        ghavamzadeh_agent(n_envs=0)


def test_hcgl_big_config_matches_the_thesis():
    exp = "ship_steering_big"
    cfg = _cfg(exp, "runs=2", "envs_per_run=3")
    assert cfg.env.preset == "big" and cfg.trainer.epochs == 50
    assert (cfg.trainer.train_episodes, cfg.trainer.eval_episodes, cfg.envs_per_run) == (800, 50, 3)
    # the thesis's 50 evaluation episodes, one per environment with the default 50 per run
    assert _cfg(exp, "runs=2").envs_per_run == 50
    h, lo = cfg.agent.high, cfg.agent.low
    assert list(h.mu) == [500.0, 500.0] and list(h.sigma) == [255.0, 255.0] and h.eps == 50.0
    assert h.fit_every == 80 and lo.fit_every == 10   # the original: 10 C_H fits per 800-episode epoch
    assert lo.eps == 5e-4 and lo.close == 2.0 and lo.horizon == 100
    agent = instantiate(cfg.agent, runs=2, seed=1, _convert_="all")
    # C_L's induced episode ends within 2 m of the set-point (phi's output is [heading error, distance])
    absorbing = agent.blocks["C_L"].absorbing
    assert absorbing(torch.tensor([[0.1, 1.9], [0.1, 2.1]], dtype=torch.float64)).squeeze(-1).tolist() == [True, False]
    assert agent.blocks["C_H"].learner.n_episodes == 80
    torch.testing.assert_close(agent.blocks["C_H"].policy.std().reshape(-1, 2)[0],
                               torch.tensor([255.0, 255.0], dtype=torch.float64))
