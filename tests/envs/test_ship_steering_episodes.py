"""Ship steering (thesis Appendix A.3): partial reset, seeding, bad input, the horizon, and a heading
controller that reaches the gate as the thesis's figures show.  Expected values are written out or
derived in the tests (``math``), not taken from the environment's code."""
import math

import pytest
import torch

from envs.ship_steering import ShipSteeringEnv

F64 = torch.float64
PI = math.pi
UMAX = PI / 12


# ---------------------------------------------------------------------------- reset and seeds
def test_partial_reset_leaves_other_envs_untouched():
    env = ShipSteeringEnv([6], "big", seed=1)
    td = env.reset()
    for _ in range(3):
        td["action"] = torch.full((6, 1), 0.1, dtype=F64)
        td = env.step(td)["next"]
    before = td.clone()
    mask = torch.tensor([True, False, True, False, False, False]).reshape(6, 1)
    td.set("_reset", mask)
    after = env.reset(td)
    keep = ~mask[:, 0]
    assert torch.equal(after["observation"][keep], before["observation"][keep])
    assert torch.equal(after["t"][keep], before["t"][keep]) and (after["t"][keep] == 3).all()
    assert (after["t"][mask[:, 0]] == 0).all()
    assert not torch.equal(after["observation"][mask[:, 0]], before["observation"][mask[:, 0]])
    assert (after["observation"][mask[:, 0], 3] == 0).all()
    # small: the reset rows go back to the fixed start
    env = ShipSteeringEnv([3], "small")
    td = env.reset()
    td["action"] = torch.full((3, 1), -0.1, dtype=F64)
    td = env.step(td)["next"]
    td.set("_reset", torch.tensor([[False], [True], [False]]))
    after = env.reset(td)
    torch.testing.assert_close(after["observation"][1], torch.tensor([0.0, 0.0, PI / 2, 0.0], dtype=F64))
    assert torch.equal(after["observation"][0], td["observation"][0])


def _trajectory(seed, steps=15):
    env = ShipSteeringEnv([8], "big", seed=seed)
    td = env.reset()
    obs = [td["observation"]]
    for k in range(steps):
        td["action"] = torch.full((8, 1), 0.1 * math.sin(k), dtype=F64)
        td = env.step_and_maybe_reset(td)[1]
        obs.append(td["observation"])
    return torch.stack(obs)


def test_seeding():
    a, b, c = _trajectory(7), _trajectory(7), _trajectory(8)
    assert torch.equal(a, b)
    assert not torch.allclose(a[0], c[0])
    env = ShipSteeringEnv([4], "big", seed=0)
    first = env.reset()["observation"]
    env.set_seed(0)
    assert torch.equal(env.reset()["observation"], first)


# ---------------------------------------------------------------------------- bad input, horizon
def test_bad_input():
    env = ShipSteeringEnv([4], "small")
    td = env.reset()
    td["action"] = torch.zeros(4, 2, dtype=F64)
    with pytest.raises(ValueError, match=r"action must have shape \[4, 1\]"):
        env.step(td)
    td["action"] = torch.zeros(4, 1, dtype=torch.float32)
    with pytest.raises(ValueError, match=r"action.*dtype torch\.float64"):
        env.step(td)
    with pytest.raises(ValueError,
                       match=r"preset must be one of \['big', 'difficult', 'small'\], got 'huge'"):
        ShipSteeringEnv([4], "huge")
    for bad in (0, -3, [2, 0]):
        with pytest.raises(ValueError, match=r"batch_size must contain only positive ints"):
            ShipSteeringEnv(bad)
    with pytest.raises(ValueError, match=r"unknown ShipSteeringParams override\(s\) \['speed'\]"):
        ShipSteeringEnv([1], speed=2.0)
    with pytest.raises(ValueError, match=r"n_steps must be a positive int, got 0"):
        ShipSteeringEnv([1], n_steps=0)
    with pytest.raises(ValueError, match=r"gate must have two distinct end points"):
        ShipSteeringEnv([1], gate=((1, 1), (1, 1)))
    with pytest.raises(ValueError, match=r"start must be 'fixed' or 'uniform'"):
        ShipSteeringEnv([1], start="random")
    with pytest.raises(ValueError, match=r"dtype must be torch.float32 or torch.float64"):
        ShipSteeringEnv([1], dtype=torch.float16)


def test_horizon_truncates():
    env = ShipSteeringEnv([2], "small", horizon=5)
    td = env.reset()
    for k in range(5):
        td["action"] = torch.full((2, 1), -0.1, dtype=F64)
        nxt = env.step(td)["next"]
        last = k == 4
        assert (nxt["truncated"] == last).all() and not nxt["terminated"].any()
        assert (nxt["done"] == last).all() and (nxt["t"] == k + 1).all()
        td = nxt
    # a rollout with auto-reset never runs past the horizon
    roll = env.rollout(12, policy=lambda td: td.set("action", torch.full((2, 1), -0.1, dtype=F64)),
                       break_when_any_done=False)
    assert roll["next", "t"].max().item() == 5
    assert roll["next", "truncated"][:, 4].all() and roll["next", "truncated"][:, 9].all()


def test_heading_controller_reaches_the_gate_like_the_thesis():
    """Steering straight at the gate's centre from the small start crosses it at the 90th step:
    J = -sum_{k<89} 0.99^k = -59.12, close to the best returns of thesis §4.3 (about -59.4)."""
    for dtype in (torch.float64, torch.float32):
        env = ShipSteeringEnv([1], "small", dtype=dtype)
        td = env.reset()
        rewards = []
        for k in range(200):
            x, y, th = td["observation"][0, :3].tolist()
            err = (math.atan2(110 - x, 110 - y) - th + PI) % (2 * PI) - PI
            td["action"] = torch.tensor([[min(max(3 * err, -UMAX), UMAX)]], dtype=dtype)
            td = env.step(td)["next"]
            rewards.append(td["reward"].item())
            if td["done"].item():
                break
        assert len(rewards) == 90 and rewards[-1] == 0.0 and set(rewards[:-1]) == {-1.0}
        assert td["terminated"].item()
        J = sum(r * 0.99**k for k, r in enumerate(rewards))
        assert J == pytest.approx(-(1 - 0.99**89) / 0.01)
