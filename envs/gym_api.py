"""Gymnasium single-environment view of every batched environment, for people with their own agent.

``import envs`` registers ``hcgl/LQR-v0``, ``hcgl/NLS-v0``, ``hcgl/ShipSteering-v0``,
``hcgl/Segway-v0`` and ``hcgl/PreyPredator-v0``; keyword arguments of ``gymnasium.make`` go to the
torch environment (``gymnasium.make("hcgl/ShipSteering-v0", preset="small")``).  Without importing
first, ``gymnasium.make("envs:hcgl/ShipSteering-v0")`` imports the package itself.

The view drives the *same* torch dynamics at batch ``[1]`` (one source of truth for the physics) and
converts to and from numpy.  It is for interoperability, not speed: training uses the batched env.
Observations and actions are ``float64`` numpy arrays by default (``dtype=torch.float32`` switches).
"""
from __future__ import annotations

import gymnasium as gym
import numpy as np
import torch
from tensordict import TensorDict

__all__ = ["HCGLGymEnv", "GYM_IDS", "register_gym_envs"]

#: gymnasium id -> (module, class) of the torch environment.
GYM_IDS = {
    "hcgl/LQR-v0": ("envs.lqr", "LQREnv"),
    "hcgl/NLS-v0": ("envs.nls", "NLSEnv"),
    "hcgl/ShipSteering-v0": ("envs.ship_steering", "ShipSteeringEnv"),
    "hcgl/Segway-v0": ("envs.segway", "SegwayEnv"),
    "hcgl/PreyPredator-v0": ("envs.prey_predator", "PreyPredatorEnv"),
}


def _box(spec, np_dtype):
    low = getattr(spec, "low", None)
    if low is None:
        shape = tuple(spec.shape[-1:])
        return gym.spaces.Box(-np.inf, np.inf, shape=shape, dtype=np_dtype)
    return gym.spaces.Box(spec.low.reshape(-1, spec.shape[-1])[0].cpu().numpy().astype(np_dtype),
                          spec.high.reshape(-1, spec.shape[-1])[0].cpu().numpy().astype(np_dtype),
                          dtype=np_dtype)


class HCGLGymEnv(gym.Env):
    """``gymnasium.Env`` over one environment of a batched :class:`envs.BatchedEnv`.

    Args:
        env_cls: the torch environment class (or its import path ``"module:Class"``).
        dtype: torch floating dtype of the simulation (default ``torch.float64``).
        **env_kwargs: forwarded to the environment (``preset=...``, ``params=...``, overrides).
    """

    metadata = {"render_modes": []}

    def __init__(self, env_cls, dtype: torch.dtype = torch.float64, **env_kwargs):
        if isinstance(env_cls, str):
            import importlib

            module, name = env_cls.split(":")
            env_cls = getattr(importlib.import_module(module), name)
        self.env = env_cls([1], dtype=dtype, **env_kwargs)
        self._np_dtype = np.float64 if dtype == torch.float64 else np.float32
        self.observation_space = _box(self.env.observation_spec["observation"], self._np_dtype)
        self.action_space = _box(self.env.action_spec, self._np_dtype)
        self._td = None

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if seed is not None:
            self.env.set_seed(int(seed))
        self._td = self.env._reset(None)
        return self._obs(), {}

    def step(self, action):
        if self._td is None:
            raise RuntimeError("HCGLGymEnv.step called before reset(); call env.reset() first")
        a = np.asarray(action)
        if a.shape != self.action_space.shape:
            raise ValueError(f"action must have shape {self.action_space.shape}, got {a.shape}")
        td = self._td
        td.set("action", torch.as_tensor(a, dtype=self.env.dtype_).reshape(1, -1))
        out = self.env._step(td)
        self._td = TensorDict({"observation": out.get("observation"), "t": out.get("t")}, batch_size=[1])
        return (self._obs(), float(out.get("reward").item()), bool(out.get("terminated").item()),
                bool(out.get("truncated").item()), {})

    def _obs(self):
        return np.array(self._td.get("observation")[0].cpu().numpy(), dtype=self._np_dtype, copy=True)


def register_gym_envs() -> None:
    """Register every ``hcgl/*`` id with gymnasium (idempotent)."""
    for gym_id, (module, name) in GYM_IDS.items():
        if gym_id in gym.registry:
            continue
        gym.register(id=gym_id, entry_point="envs.gym_api:HCGLGymEnv",
                     kwargs={"env_cls": f"{module}:{name}"}, disable_env_checker=True)
