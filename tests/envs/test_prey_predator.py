"""Tests of the prey-predator environment (thesis Appendix A.5).

Expected values are computed by hand in the tests (``math``) or with an independent numpy
orientation test; the environment's own geometry helpers are not used to check themselves.
"""
from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from torchrl.envs.utils import check_env_specs, step_mdp

from envs._base import wrap_angle
from envs.geometry import segment_hit_times, segments_tensors
from envs.prey_predator import PreyPredatorEnv, PreyPredatorParams

F64 = torch.float64
OBSTACLES = [((1.0, 3.48), (5.0, 3.48)), ((-3.0, -1.5), (-3.0, 1.25)),
             ((-3.0, 1.25), (-1.48, 1.25)), ((-1.48, 1.25), (-1.48, -1.5))]
W_PREY = 2.1666


def _env(batch=(1,), dtype=F64, seed=0, **kw):
    """The environment with the text reading of A.5's prey (rules 1-5), unless ``prey_policy`` is given."""
    return PreyPredatorEnv(list(batch), dtype=dtype, seed=seed, **{"prey_policy": "text", **kw})


def _step(env, state, action):
    """One env.step from a hand-made state; returns the "next" sub-tensordict."""
    td = env.reset()
    td["observation"] = torch.as_tensor(state, dtype=env.dtype_).reshape(*env.batch_size, 6)
    td["action"] = torch.as_tensor(action, dtype=env.dtype_).reshape(*env.batch_size, 2)
    return env.step(td)["next"]


def _chase(td, noise_gen=None):
    """Predator policy: full speed, proportional turn toward the prey (optionally noisy)."""
    s = td["observation"]
    err = wrap_angle(torch.atan2(s[..., 4] - s[..., 1], s[..., 3] - s[..., 0]) - s[..., 2])
    omega = (2.0 * err).clamp(-1.666, 1.666)
    v = torch.ones_like(omega)
    if noise_gen is not None:
        omega = omega + 0.8 * torch.randn(omega.shape, generator=noise_gen, dtype=omega.dtype)
    td["action"] = torch.stack([v, omega], -1)
    return td


# ---------------------------------------------------------------------- independent geometry
def _orient(ax, ay, bx, by, cx, cy):
    return np.sign((bx - ax) * (cy - ay) - (by - ay) * (cx - ax))


def _on_box(ax, ay, bx, by, cx, cy):
    return ((np.minimum(ax, bx) <= cx) & (cx <= np.maximum(ax, bx))
            & (np.minimum(ay, by) <= cy) & (cy <= np.maximum(ay, by)))


def _segments_touch(p, q, a, b):
    """Closed segments p-q and a-b share a point (touching counts); arrays [..., 2], float64."""
    px, py, qx, qy = p[..., 0], p[..., 1], q[..., 0], q[..., 1]
    ax, ay, bx, by = a[0], a[1], b[0], b[1]
    o1, o2 = _orient(px, py, qx, qy, ax, ay), _orient(px, py, qx, qy, bx, by)
    o3, o4 = _orient(ax, ay, bx, by, px, py), _orient(ax, ay, bx, by, qx, qy)
    general = (o1 != o2) & (o3 != o4)
    col = ((o1 == 0) & _on_box(px, py, qx, qy, ax, ay)) | ((o2 == 0) & _on_box(px, py, qx, qy, bx, by)) \
        | ((o3 == 0) & _on_box(ax, ay, bx, by, px, py)) | ((o4 == 0) & _on_box(ax, ay, bx, by, qx, qy))
    return general | col


def test_independent_intersection_helper_sanity():
    p, q = np.array([0.0, 0.0]), np.array([2.0, 0.0])
    assert _segments_touch(p, q, (1.0, -1.0), (1.0, 1.0))
    assert not _segments_touch(p, q, (3.0, -1.0), (3.0, 1.0))
    assert _segments_touch(p, q, (2.0, 0.0), (2.0, 1.0))          # touching end point
    assert not _segments_touch(p, q, (0.0, 1.0), (2.0, 1.0))      # parallel


# ---------------------------------------------------------------------- specs
@pytest.mark.parametrize("batch", [[1], [64], [3, 5]])
def test_check_env_specs(batch):
    env = PreyPredatorEnv(batch, seed=3)
    check_env_specs(env, seed=3)
    assert env.observation_spec["observation"].shape == (*batch, 6)
    assert env.action_spec.shape == (*batch, 2)
    assert torch.allclose(env.action_spec.space.low[(0,) * len(batch)], torch.tensor([0.0, -1.666]))
    assert torch.allclose(env.action_spec.space.high[(0,) * len(batch)], torch.tensor([1.0, 1.666]))
    assert env.horizon == 500 and env.gamma == 0.99


def test_params_constants():
    p = PreyPredatorParams()
    assert (p.field_low, p.field_high, p.dt) == (-5.0, 5.0, 0.1)
    assert (p.predator_v_max, p.predator_omega_max) == (1.0, 1.666)
    assert (p.prey_v_max, p.prey_omega_max) == (1.3, 2.1666)
    assert p.catch_radius == 0.4 and p.stop_fraction == 0.99
    assert (p.prey_far, p.prey_near, p.prey_v_mid, p.prey_v_near) == (3.0, 1.5, 0.65, 1.3)
    assert p.prey_gain == pytest.approx(1 / math.pi)
    assert (p.collision_lookahead, p.invert_distance) == (1.5, 0.9)
    assert [((s[0], s[1]), (s[2], s[3])) for s in p.obstacles] == OBSTACLES
    with pytest.raises(Exception):
        p.dt = 0.2  # frozen


# ---------------------------------------------------------------------- dynamics by hand
def test_open_space_step_hand_computed():
    # predator at (0, -3) heading 0.3; prey at (3.5, -3.5) heading 1.0: distance > 3, so the
    # prey does not translate (v = 0) but turns with omega = wrap(attack - theta)/pi.
    env = _env()
    nxt = _step(env, [0.0, -3.0, 0.3, 3.5, -3.5, 1.0], [0.8, 0.5])
    s = nxt["observation"][0].tolist()
    xp, yp = 0.0 + math.cos(0.3) * 0.8 * 0.1, -3.0 + math.sin(0.3) * 0.8 * 0.1
    thp = 0.3 + 0.5 * 0.1
    attack = math.atan2(-3.5 - (-3.0), 3.5 - 0.0)
    thq = 1.0 + 0.1 * (attack - 1.0) / math.pi
    assert s == pytest.approx([xp, yp, thp, 3.5, -3.5, thq], abs=1e-12)
    assert nxt["reward"].item() == pytest.approx(-math.hypot(3.5 - xp, -3.5 - yp), abs=1e-12)
    assert not nxt["terminated"].item() and not nxt["truncated"].item()
    assert nxt["t"].item() == 1


def test_action_clipped_inside_dynamics():
    env = _env()
    nxt = _step(env, [0.0, -3.0, 0.0, 3.5, -3.5, 0.0], [2.0, -5.0])
    x, y, th = nxt["observation"][0, :3].tolist()
    assert x == pytest.approx(0.1, abs=1e-12) and y == pytest.approx(-3.0, abs=1e-12)
    assert th == pytest.approx(-0.1666, abs=1e-12)


def test_heading_wrapped():
    env = _env()
    nxt = _step(env, [0.0, -3.0, math.pi - 0.05, 3.5, -3.5, 0.0], [0.0, 1.0])
    assert nxt["observation"][0, 2].item() == pytest.approx(-math.pi + 0.05, abs=1e-12)


def test_driven_at_wall_stops_at_99_percent():
    # predator at (3, 3.43) heading up at 1 m/s: the move (3, 3.43)->(3, 3.53) crosses y = 3.48 at
    # half way, so it stops at 3.43 + 0.99 * 0.05.
    env = _env()
    nxt = _step(env, [3.0, 3.43, math.pi / 2, -4.0, -4.0, 0.0], [1.0, 0.0])
    x, y = nxt["observation"][0, :2].tolist()
    assert x == pytest.approx(3.0, abs=1e-12) and y == pytest.approx(3.43 + 0.99 * 0.05, abs=1e-12)
    # a border blocks the same way: (4.95, 0) -> x = 4.95 + 0.99 * 0.05
    nxt = _step(env, [4.95, 0.0, 0.0, -4.0, -4.0, 0.0], [1.0, 0.0])
    assert nxt["observation"][0, 0].item() == pytest.approx(4.95 + 0.99 * 0.05, abs=1e-12)
    # the chain's vertical link x = -1.48, approached from the right
    nxt = _step(env, [-1.43, 0.0, math.pi, 4.0, 4.0, 0.0], [1.0, 0.0])
    assert nxt["observation"][0, 0].item() == pytest.approx(-1.43 - 0.99 * 0.05, abs=1e-12)


def test_pushing_into_wall_never_passes_float32():
    env = _env(dtype=torch.float32)
    td = env.reset()
    td["observation"] = torch.tensor([[3.0, 3.3, math.pi / 2, -4.0, -4.5, 0.0]])
    for _ in range(60):
        td["action"] = torch.tensor([[1.0, 0.0]])
        td = step_mdp(env.step(td))
        y = float(td["observation"][0, 1])
        assert y < 3.48
    assert y > 3.4799


# ---------------------------------------------------------------------- catch / line of sight
def test_catch_through_wall_does_not_count():
    # predator at (-3.2, 0) left of the chain link x = -3; prey at (-2.9, 0) heading into the link.
    # The prey (distance 0.3 -> v = 1.3) stops at -2.9 - 0.99 * 0.1; distance 0.201 < 0.4 but the
    # link is between them.
    env = _env()
    nxt = _step(env, [-3.2, 0.0, 0.0, -2.9, 0.0, math.pi], [0.0, 0.0])
    assert nxt["observation"][0, 3].item() == pytest.approx(-2.999, abs=1e-12)
    assert nxt["reward"].item() == pytest.approx(-0.201, abs=1e-12)
    assert not nxt["terminated"].item() and not nxt["done"].item()


def test_catch_in_open_space_terminates():
    # same geometry in the open: the prey moves from 2.1 to 2.1 - 0.13 = 1.97, distance 0.17
    env = _env()
    nxt = _step(env, [1.8, -2.0, 0.0, 2.1, -2.0, math.pi], [0.0, 0.0])
    assert nxt["observation"][0, 3].item() == pytest.approx(1.97, abs=1e-12)
    assert nxt["reward"].item() == pytest.approx(-0.17, abs=1e-12)
    assert nxt["terminated"].item() and nxt["done"].item()


def test_line_of_sight_method():
    env = _env([3])
    s = torch.tensor([[-3.2, 0.0, 0, -2.8, 0.0, 0],      # through the link x = -3
                      [-3.2, 1.25, 0, -2.8, 1.25, 0],    # collinear with the top link, touching vertex
                      [1.8, -2.0, 0, 2.1, -2.0, 0]], dtype=F64)
    assert env.line_of_sight(s).tolist() == [False, False, True]


# ---------------------------------------------------------------------- random episodes
def test_no_robot_ever_crosses_an_obstacle():
    torch.manual_seed(0)
    n, steps = 256, 200
    env = PreyPredatorEnv([n], seed=11)
    gen = torch.Generator().manual_seed(5)
    td = env.reset()
    starts, ends, commanded = [], [], []
    for _ in range(steps):
        # first half: pure chase (gets stuck on walls); second half: noisy chase (explores)
        pure = _chase(td.clone())["action"]
        noisy = _chase(td, noise_gen=gen)["action"]
        act = torch.cat([pure[: n // 2], noisy[n // 2:]])
        td["action"] = act.clamp(env.action_spec.space.low, env.action_spec.space.high)
        td, td_next = env.step_and_maybe_reset(td)
        starts.append(td["observation"].clone())
        ends.append(td["next", "observation"].clone())
        commanded.append(td["action"][:, 0].clone() * 0.1)
        td = td_next
    s0 = torch.stack(starts).double().numpy()   # [T, n, 6]
    s1 = torch.stack(ends).double().numpy()
    lo, hi = -5.0, 5.0
    assert (s1[..., [0, 1, 3, 4]] >= lo).all() and (s1[..., [0, 1, 3, 4]] <= hi).all()
    assert (np.abs(s1[..., [2, 5]]) <= math.pi + 1e-6).all()
    for robot in (0, 3):
        p, q = s0[..., robot:robot + 2], s1[..., robot:robot + 2]
        for a, b in OBSTACLES:
            touch = _segments_touch(p, q, a, b)
            assert not touch.any(), f"robot {robot} crossed {a}-{b} {int(touch.sum())} times"
    # the test must actually exercise the walls: many predator moves were shortened
    moved = np.hypot(*(s1[..., :2] - s0[..., :2]).transpose(2, 0, 1))
    blocked = moved < 0.98 * torch.stack(commanded).double().numpy()
    assert blocked.sum() > 100


# ---------------------------------------------------------------------- reset, seeding, start
def test_partial_reset_leaves_other_envs_untouched():
    env = PreyPredatorEnv([8], seed=2)
    td = env.reset()
    for _ in range(3):
        td["action"] = env.action_spec.rand()
        td = step_mdp(env.step(td))
    before = td["observation"].clone()
    mask = torch.tensor([True, False, False, True, False, True, False, False]).unsqueeze(-1)
    td["_reset"] = mask
    out = env.reset(td)
    keep = ~mask.squeeze(-1)
    assert torch.equal(out["observation"][keep], before[keep])
    assert (out["t"][keep] == 3).all()
    assert (out["t"][~keep] == 0).all()
    assert not torch.equal(out["observation"][~keep], before[~keep])


def test_seeding_reproducible():
    def run(seed):
        env = PreyPredatorEnv([16], seed=seed)
        td, obs = env.reset(), []
        for _ in range(40):
            td, td_next = env.step_and_maybe_reset(_chase(td))
            obs.append(td["next", "observation"])
            td = td_next
        return torch.stack(obs)

    a, b, c = run(7), run(7), run(8)
    assert torch.equal(a, b)
    assert not torch.allclose(a, c)


def test_start_states():
    env = PreyPredatorEnv([4096], seed=1)
    s = env.reset()["observation"]
    d = torch.hypot(s[:, 3] - s[:, 0], s[:, 4] - s[:, 1])
    assert (d > 0.4).all()
    assert (s[:, [0, 1, 3, 4]].abs() <= 5).all()
    assert (s[:, [2, 5]] >= -math.pi).all() and (s[:, [2, 5]] <= math.pi).all()
    # roughly uniform: positions fill the field, headings the circle
    assert s[:, 0].min() < -4.9 and s[:, 0].max() > 4.9 and s[:, 5].min() < -3.1 and s[:, 5].max() > 3.1
    # a larger exclusion radius is honoured by the retry loop; an impossible one raises
    s = PreyPredatorEnv([512], seed=1, start_min_distance=6.0).reset()["observation"]
    assert (torch.hypot(s[:, 3] - s[:, 0], s[:, 4] - s[:, 1]) > 6.0).all()
    with pytest.raises(RuntimeError, match="start states"):
        PreyPredatorEnv([4], seed=1, start_min_distance=20.0, start_max_retries=3).reset()


# ---------------------------------------------------------------------- bad input
def test_bad_action_shape_and_dtype():
    env = PreyPredatorEnv([4], seed=0)
    td = env.reset()
    td["action"] = torch.zeros(4, 3)
    with pytest.raises(ValueError, match=r"action must have shape \[4, 2\]"):
        env._step(td)
    td["action"] = torch.zeros(4, 2, dtype=F64)
    with pytest.raises(ValueError, match="dtype torch.float32"):
        env._step(td)


@pytest.mark.parametrize("bad", [0, -1, [2, 0], [], [1.5]])
def test_bad_batch_size(bad):
    with pytest.raises(ValueError, match="batch_size"):
        PreyPredatorEnv(bad)


@pytest.mark.parametrize("kw, name", [({"stop_fraction": 1.0}, "stop_fraction"), ({"dt": 0.0}, "dt"),
                                      ({"horizon": 0}, "horizon"), ({"prey_near": 4.0}, "prey_near"),
                                      ({"obstacles": ((0, 0, 1),)}, "obstacles"),
                                      ({"wall_turn": "away"}, "wall_turn"),
                                      ({"prey_policy": "mushroom"}, "prey_policy")])
def test_bad_params(kw, name):
    with pytest.raises(ValueError, match=name):
        PreyPredatorEnv([1], **kw)


# ---------------------------------------------------------------------- horizon
def test_truncated_at_horizon():
    env = _env([2], horizon=3)
    td = env.reset()
    td["observation"] = torch.tensor([[-4.0, -4.0, 0.0, 4.0, 4.0, 0.0]] * 2, dtype=F64)
    flags = []
    for k in range(3):
        td["action"] = torch.zeros(2, 2, dtype=F64)
        td = env.step(td)
        flags.append(td["next", "truncated"].all().item())
        assert (td["next", "t"] == k + 1).all()
        assert (td["next", "done"] == td["next", "truncated"]).all()
        td = step_mdp(td)
    assert flags == [False, False, True]


# ---------------------------------------------------------------------- geometry helper
def test_segment_hit_times_cases():
    segs = segments_tensors([(1.0, -1.0, 1.0, 1.0), (0.0, 1.0, 2.0, 1.0), (2.0, 0.0, 2.0, 1.0)], F64)
    o = torch.zeros((), dtype=F64)
    t, hit, _, _ = segment_hit_times(o, o, torch.tensor(2.0, dtype=F64), o, segs)
    assert hit.tolist() == [True, False, True]          # crossing, parallel, touching end point
    assert t[0].item() == pytest.approx(0.5) and t[2].item() == pytest.approx(1.0)
    # a query starting on a segment's line: closed start hits it, open start does not
    one = torch.tensor(1.0, dtype=F64)
    _, hit_closed, _, _ = segment_hit_times(one, o, one, o, segs)
    _, hit_open, _, _ = segment_hit_times(one, o, one, o, segs, open_start=True)
    assert hit_closed[0].item() and not hit_open[0].item()
