"""Tests of the prey's evasion policy of the prey-predator environment (thesis Appendix A.5,
rules 1-5): expected actions computed by hand (``math``) from the rules' text."""
from __future__ import annotations

import math

import pytest
import torch

from envs.prey_predator import PreyPredatorEnv

F64 = torch.float64
W_PREY = 2.1666


def _env(batch=(1,), dtype=F64, seed=0, **kw):
    """The environment with the text reading of A.5's prey (rules 1-5), unless ``prey_policy`` is given."""
    return PreyPredatorEnv(list(batch), dtype=dtype, seed=seed, **{"prey_policy": "text", **kw})


@pytest.mark.parametrize("d, v", [(3.2, 0.0), (3.0, 0.65), (2.0, 0.65), (1.5, 1.3), (0.5, 1.3)])
def test_prey_velocity_bands(d, v):
    # predator at (-2, -3.5), prey d to its right heading away (+x): the flight direction, omega 0
    env = _env()
    s = torch.tensor([[-2.0, -3.5, 0.0, -2.0 + d, -3.5, 0.0]], dtype=F64)
    a = env.prey_action(s)
    assert a.shape == (1, 2)
    assert a[0, 0].item() == pytest.approx(v, abs=1e-12)
    assert a[0, 1].item() == pytest.approx(0.0, abs=1e-12)


@pytest.mark.parametrize("theta", [0.5, -2.0, math.pi / 2])
def test_prey_heading_gain(theta):
    # attack angle 0 (predator due left of the prey): omega = (0 - theta) / pi
    env = _env()
    s = torch.tensor([[-2.0, -3.5, 0.0, 0.0, -3.5, theta]], dtype=F64)
    assert env.prey_action(s)[0, 1].item() == pytest.approx(-theta / math.pi, abs=1e-12)


def test_prey_avoidance_rotation_and_inversion():
    env = _env([4])
    s = torch.tensor([
        # right border 1 m ahead, heading slightly down: turn clockwise (down along the wall)
        [0.0, 0.0, 0.0, 4.0, 0.0, -0.3],
        # mirror: heading slightly up -> counter-clockwise
        [0.0, 0.0, 0.0, 4.0, 0.0, 0.3],
        # as the first, but 0.4 m above the bottom border: the clockwise ray (heading -0.3 - 0.21666,
        # length 0.9, reaching y = -4.6 - 0.9 sin(0.51666) < -5) hits the bottom border -> inverted
        [0.0, -4.6, 0.0, 4.0, -4.6, -0.3],
        # the segment y = 3.48 ahead (1.0 m), heading up and a bit left: turn toward -x (ccw)
        [-1.0, -1.0, 0.0, 3.0, 2.5, math.pi / 2 + 0.2],
    ], dtype=F64)
    a = env.prey_action(s)
    assert a[:, 1].tolist() == pytest.approx([-W_PREY, W_PREY, W_PREY, W_PREY], abs=1e-12)
    assert a[:, 0].tolist() == pytest.approx([0.0, 0.0, 0.0, 0.0])  # all > 3 m away
    # wall_turn="back", rule 4's other reading: the larger turn. Rows 1, 2 and 4 turn the other way;
    # in row 3 the counter-clockwise ray (heading -0.3 + 0.21666 from (4, -4.6), length 0.9, ends at
    # x = 4.897, y = -4.675) meets no other segment, so it is not inverted and stays ccw.
    back = _env([4], wall_turn="back").prey_action(s)
    assert back[:, 1].tolist() == pytest.approx([W_PREY, -W_PREY, W_PREY, -W_PREY], abs=1e-12)


def test_prey_orig_policy_hand_computed():
    # prey_policy="orig" (module docstring a-c): gain 1/pi per 0.1 s step, i.e. omega = error / (0.1 pi)
    env = PreyPredatorEnv([6], dtype=F64, prey_policy="orig")
    # the class default is the experiments' prey, the original's
    assert PreyPredatorEnv([1]).params.prey_policy == "orig"
    s = torch.tensor([
        # free, flight direction 0, heading pi/2: error -pi/2 -> -5 rad/s, clipped
        [-1.0, 0.0, 0.0, 0.0, 0.0, math.pi / 2],
        # free, heading 0.1: -0.1 / (0.1 pi) = -1/pi
        [-1.0, 0.0, 0.0, 0.0, 0.0, 0.1],
        # the right border 1 m along the flight direction 0; its direction (0, +10) is pi/2
        # counter-clockwise of it -> sign +1, target pi/2, error pi/2 -> clipped +W; the sideways
        # ray (4, 0) -> (4, 0.9) is free
        [3.0, 0.0, 0.0, 4.0, 0.0, 0.0],
        # the same in the top pocket: the sideways ray (4, 4.5) -> (4, 5.4) hits the top border ->
        # inverted, error -pi -> -W
        [3.0, 4.5, 0.0, 4.0, 4.5, 0.0],
        # flight direction atan2(1, 0.5) = 1.1071 toward the segment y = 3.48 (0.48 / sin 1.1071 =
        # 0.537 m ahead); its direction (+4, 0) is 1.1071 clockwise of it -> sign -1, target
        # 1.1071 - pi/2 = -0.4636, heading 0: omega = -0.4636 / (0.1 pi) = -1.4758; sideways ray
        # (3, 3) -> (3, 2.1) free
        [2.5, 2.0, 0.0, 3.0, 3.0, 0.0],
        # as row 3 but 3.5 m away (v = 0): no look-ahead, plain flight control, error 0.3 -> 0.9549
        [0.5, 0.0, 0.0, 4.0, 0.0, -0.3],
    ], dtype=F64)
    a = env.prey_action(s)
    assert a[:, 0].tolist() == pytest.approx([1.3, 1.3, 1.3, 1.3, 1.3, 0.0], abs=1e-12)
    assert a[:, 1].tolist() == pytest.approx(
        [-W_PREY, -1 / math.pi, W_PREY, -W_PREY, -0.46364760900080615 / (0.1 * math.pi),
         0.3 / (0.1 * math.pi)], abs=1e-9)
    # the text reading of the same rows differs (its gain is 10x smaller, its rays follow the heading)
    assert _env([6]).prey_action(s)[1, 1].item() == pytest.approx(-0.1 / math.pi, abs=1e-12)


def test_prey_action_batched_shape():
    env = _env([3, 5], dtype=torch.float32)
    td = env.reset()
    a = env.prey_action(td["observation"])
    assert a.shape == (3, 5, 2) and a.dtype == torch.float32
    assert (a[..., 0] >= 0).all() and (a[..., 0] <= 1.3 + 1e-6).all()
    assert (a[..., 1].abs() <= W_PREY + 1e-6).all()
