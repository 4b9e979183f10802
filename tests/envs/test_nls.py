"""NLS: a hand-computed noiseless step, the noise model and the reward region."""
import math

import pytest
import torch
from tensordict import TensorDict
from torchrl.envs.utils import check_env_specs

from envs import NLSEnv


@pytest.mark.parametrize("batch", [[1], [64], [3, 5]])
def test_specs(batch):
    check_env_specs(NLSEnv(batch, seed=0))


def _step(env, x, u):
    td = TensorDict({"observation": torch.tensor(x, dtype=env.dtype_), "t": torch.zeros(len(x), 1, dtype=torch.long),
                     "action": torch.tensor(u, dtype=env.dtype_)}, batch_size=[len(x)])
    return env._step(td)


@pytest.mark.parametrize("coupling", [0.2, 0.1])
def test_noiseless_step_by_hand(coupling):
    env = NLSEnv([2], noise_std=0.0, coupling=coupling, dtype=torch.float64)
    out = _step(env, [[1.0, 0.5], [0.05, 0.0]], [[2.0], [0.0]])
    x2 = 0.5 + 1 / (1 + math.exp(-2.0)) - 0.5
    x1 = 1.0 - coupling * x2
    torch.testing.assert_close(out["observation"][0], torch.tensor([x1, x2], dtype=torch.float64))
    torch.testing.assert_close(out["observation"][1], torch.tensor([0.05, 0.0], dtype=torch.float64))
    assert out["reward"].squeeze(-1).tolist() == [0.0, 1.0]  # ||(0.05, 0)|| < 0.1


def test_noise_model():
    n = 20000
    sep = _step(NLSEnv([n], seed=1, dtype=torch.float64), [[0.0, 0.0]] * n, [[0.0]] * n)["observation"]
    # separate draws: x2 = eta2, x1 = -0.2 eta2 + eta1 -> var(x1) = 0.02^2 (1 + 0.04)
    assert abs(sep[:, 1].std().item() - 0.02) < 0.001
    assert abs(sep[:, 0].std().item() - 0.02 * math.sqrt(1.04)) < 0.001
    shared = _step(NLSEnv([n], seed=1, shared_noise=True, coupling=0.1, dtype=torch.float64),
                   [[0.0, 0.0]] * n, [[0.0]] * n)["observation"]
    torch.testing.assert_close(shared[:, 0], 0.9 * shared[:, 1])  # x1 = eta - 0.1 eta


def test_start_and_horizon():
    env = NLSEnv([1000], seed=0, dtype=torch.float64)
    x = env.reset()["observation"]
    assert (x[:, 1] == 0).all() and abs(x[:, 0].mean().item() - 1) < 1e-4
    td = env.rollout(80)
    assert td.shape[-1] == 80 and td["next", "truncated"][:, -1].all()
