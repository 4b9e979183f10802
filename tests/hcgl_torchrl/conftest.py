"""A tiny deterministic environment whose traces can be written out by hand.

x' = x + u, reward = x' (the next state), terminated when x' >= terminate_at, truncated at the
horizon; each environment starts at its own ``starts`` value (the "per-env seed" of the tests).
This folder goes on ``sys.path`` for ``train_helpers`` (the tests that run ``train.py``).
"""
import sys
from pathlib import Path

import pytest
import torch
from tensordict import TensorDict
from torchrl.data import Categorical, Composite, Unbounded
from torchrl.envs import EnvBase

sys.path.insert(0, str(Path(__file__).parent))   # train_helpers


class TinyEnv(EnvBase):
    def __init__(self, starts, horizon=100, terminate_at=float("inf")):
        starts = torch.as_tensor(starts, dtype=torch.float32)
        super().__init__(batch_size=starts.shape)
        self.starts, self.horizon, self.terminate_at = starts, horizon, terminate_at
        B = self.batch_size
        self.observation_spec = Composite(observation=Unbounded(shape=(*B, 1)),
                                          t=Unbounded(shape=(*B, 1), dtype=torch.int64), shape=B)
        self.action_spec = Unbounded(shape=(*B, 1))
        self.reward_spec = Unbounded(shape=(*B, 1))
        flag = lambda: Categorical(2, shape=(*B, 1), dtype=torch.bool)  # noqa: E731
        self.done_spec = Composite(done=flag(), terminated=flag(), truncated=flag(), shape=B)

    def _reset(self, td):
        B = self.batch_size
        f = torch.zeros((*B, 1), dtype=torch.bool)
        return TensorDict({"observation": self.starts.unsqueeze(-1).clone(), "t": torch.zeros((*B, 1), dtype=torch.int64),
                           "done": f, "terminated": f.clone(), "truncated": f.clone()}, batch_size=B)

    def _step(self, td):
        x = td["observation"] + td["action"]
        t = td["t"] + 1
        term = x >= self.terminate_at
        trunc = (t >= self.horizon) & ~term
        return TensorDict({"observation": x, "t": t, "reward": x.clone(), "done": term | trunc,
                           "terminated": term, "truncated": trunc}, batch_size=self.batch_size)

    def _set_seed(self, seed):
        pass


@pytest.fixture
def tiny_env():
    return TinyEnv
