"""Shared behaviour of every environment: bad input, partial resets, seeding, gymnasium view."""
import gymnasium as gym
import numpy as np
import pytest
import torch
from gymnasium.utils.env_checker import check_env
from tensordict import TensorDict

import envs
from envs import LQREnv, NLSEnv
from envs.gym_api import GYM_IDS


@pytest.mark.parametrize("bad", [0, -1, [0], [3, 0], [2.5], "4", []])
def test_non_positive_batch_size(bad):
    with pytest.raises(ValueError, match="batch_size"):
        LQREnv(bad)


def test_bad_dtype_argument():
    with pytest.raises(ValueError, match="dtype must be torch.float32 or torch.float64"):
        NLSEnv([1], dtype=torch.int64)


def test_wrong_action_shape_and_dtype():
    env = LQREnv([3, 5], dim=2)
    td = env.reset()
    with pytest.raises(ValueError, match=r"action must have shape \[3, 5, 2\].*got shape \[3, 5, 3\]"):
        env.step(td.set("action", torch.zeros(3, 5, 3)))
    with pytest.raises(ValueError, match=r"dtype torch.float32.*dtype torch.float64"):
        env.step(td.set("action", torch.zeros(3, 5, 2, dtype=torch.float64)))


def test_partial_reset_keeps_other_envs():
    env = LQREnv([2, 3], start="uniform", seed=0)
    td = env.reset()
    td = env.step(td.set("action", torch.ones(2, 3, 2)))
    from torchrl.envs.utils import step_mdp
    td = step_mdp(td)
    before = td["observation"].clone()
    mask = torch.tensor([[True, False, False], [False, False, True]]).unsqueeze(-1)
    out = env.reset(td.clone().set("_reset", mask))
    keep = ~mask.squeeze(-1)
    assert torch.equal(out["observation"][keep], before[keep])
    assert (out["t"][keep] == 1).all() and (out["t"][~keep] == 0).all()
    assert not torch.equal(out["observation"][~keep], before[~keep])


@pytest.mark.parametrize("gym_id", list(GYM_IDS))
def test_gymnasium_view_passes_check_env(gym_id):
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        env = gym.make(gym_id)
        check_env(env.unwrapped, skip_render_check=True)
    o1, _ = env.reset(seed=5)
    traj1 = [env.step(np.zeros(env.action_space.shape))[0] for _ in range(5)]
    o2, _ = env.reset(seed=5)
    traj2 = [env.step(np.zeros(env.action_space.shape))[0] for _ in range(5)]
    np.testing.assert_array_equal(o1, o2)
    np.testing.assert_array_equal(np.stack(traj1), np.stack(traj2))
    with pytest.raises(ValueError, match="action must have shape"):
        env.step(np.zeros(7))


def test_gymnasium_view_matches_batched_env():
    g = gym.make("hcgl/LQR-v0", dim=2).unwrapped
    o, _ = g.reset(seed=0)
    o, r, *_ = g.step(np.array([1.0, -2.0]))
    env = LQREnv([1], dim=2, dtype=torch.float64)
    td = env.reset()
    out = env.step(td.set("action", torch.tensor([[1.0, -2.0]], dtype=torch.float64)))
    np.testing.assert_allclose(o, out["next", "observation"][0].numpy())
    assert r == pytest.approx(out["next", "reward"].item())


def test_wrong_state_dtype_is_named():
    env = LQREnv([2], dim=2, dtype=torch.float64)
    td = TensorDict({"observation": torch.zeros(2, 2), "t": torch.zeros(2, 1, dtype=torch.long),
                     "action": torch.zeros(2, 2, dtype=torch.float64)}, batch_size=[2])
    with pytest.raises(ValueError, match=r"observation must have trailing size 2 and dtype torch.float64"):
        env.step(td)
