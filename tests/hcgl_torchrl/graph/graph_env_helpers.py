"""Small deterministic environments whose returns can be written out by hand.

``CounterEnv``: sub-environment ``i`` (``first_index`` + flat index over the batch) observes ``[i, t]``
(t = steps since its reset), receives reward ``i + 1 + a`` for action ``a`` and terminates after
``h_i = horizon + i % 2`` steps (so neighbours end at different times and resets are partial).  With
the policy ``a = t`` its episode return is ``J_i = sum_{k < h_i} gamma^k (i + 1 + k)`` and its length
``h_i``.  Optional extra observation entries: ``("agent", "pos") = [i, 10 t]``, ``"position" = [i, t]``,
``"velocity" = [100 + t]`` and ``"pixels"`` of shape ``[2, 3, 3]`` filled with ``i + t``.
``IndexGymEnv`` is the same counter as a gymnasium env, for ``GymWrapper`` over a vector env.
"""
import gymnasium as gym
import numpy as np
import torch
from tensordict import TensorDict
from torchrl.data import Categorical, Composite, Unbounded
from torchrl.envs import EnvBase

GAMMA = 0.5


def counter_return(i, horizon=2, gamma=GAMMA):
    """Return and length of sub-env ``i``'s episode under the policy ``a = t`` (closed form above)."""
    h = horizon + i % 2
    return sum(gamma ** k * (i + 1 + k) for k in range(h)), h


class CounterEnv(EnvBase):
    gamma = GAMMA

    def __init__(self, batch_size=(), horizon=2, obs_key="observation", extras=False, first_index=0):
        super().__init__(batch_size=torch.Size(batch_size))
        B = self.batch_size
        n = max(B.numel(), 1)
        self.index = first_index + torch.arange(n, dtype=torch.float32).reshape(*B, 1)
        self.h = (horizon + self.index % 2)
        self.obs_key, self.extras = obs_key, extras
        obs = {obs_key: Unbounded(shape=(*B, 2))}
        if extras:
            obs["agent"] = Composite(pos=Unbounded(shape=(*B, 2)), shape=B)
            obs.update(position=Unbounded(shape=(*B, 2)), velocity=Unbounded(shape=(*B, 1)),
                       pixels=Unbounded(shape=(*B, 2, 3, 3)))
        self.observation_spec = Composite(obs, shape=B)
        self.action_spec = Unbounded(shape=(*B, 1))
        self.reward_spec = Unbounded(shape=(*B, 1))
        flag = lambda: Categorical(2, shape=(*B, 1), dtype=torch.bool)  # noqa: E731
        self.done_spec = Composite(done=flag(), terminated=flag(), truncated=flag(), shape=B)
        self.t = torch.zeros(*B, 1)
        self.seeds = []

    def _obs(self):
        B, i, t = self.batch_size, self.index, self.t
        out = {self.obs_key: torch.cat([i, t], -1)}
        if self.extras:
            out["agent"] = TensorDict(pos=torch.cat([i, 10 * t], -1), batch_size=B)
            out.update(position=torch.cat([i, t], -1), velocity=100 + t,
                       pixels=(i + t).reshape(*B, 1, 1, 1).expand(*B, 2, 3, 3).clone())
        return out

    def _reset(self, td):
        B = self.batch_size
        mask = td.get("_reset").reshape(*B, 1) if td is not None and "_reset" in td.keys() else None
        self.t = torch.zeros(*B, 1) if mask is None else torch.where(mask, 0.0, self.t)
        f = torch.zeros((*B, 1), dtype=torch.bool)
        return TensorDict({**self._obs(), "done": f, "terminated": f.clone(), "truncated": f.clone()}, batch_size=B)

    def _step(self, td):
        r = self.index + 1 + td["action"]
        self.t = self.t + 1
        term = self.t >= self.h
        return TensorDict({**self._obs(), "reward": r, "done": term, "terminated": term.clone(),
                           "truncated": torch.zeros_like(term)}, batch_size=self.batch_size)

    def _set_seed(self, seed):
        self.seeds.append(seed)


class IndexGymEnv(gym.Env):
    """The counter of ``CounterEnv`` for sub-env ``index``, as a gymnasium env (float32 Box spaces)."""

    def __init__(self, index, horizon=2):
        self.index, self.h = index, horizon + index % 2
        self.observation_space = gym.spaces.Box(-1e3, 1e3, (2,), np.float32)
        self.action_space = gym.spaces.Box(-1e3, 1e3, (1,), np.float32)

    def _obs(self):
        return np.array([self.index, self.t], np.float32)

    def reset(self, seed=None, options=None):
        super().reset(seed=seed)
        self.t = 0
        return self._obs(), {}

    def step(self, action):
        r = float(self.index + 1 + action[0])
        self.t += 1
        return self._obs(), r, self.t >= self.h, False, {}
