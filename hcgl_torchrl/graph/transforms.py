"""Environment-side pieces of the control graph: the reward interface and the carried-state primer.

TorchRL's ``step_mdp`` drops the reward from the root, so the reward interface of thesis §4.1.1
("the last reward produced by the environment") is carried by :class:`RewardInterface`, which copies
``("next", "reward")`` to ``("next", "hcgl", "env", "reward")``; the graph's primer declares it and
writes zero on (partial) resets.
"""
from __future__ import annotations

import torch
from tensordict import TensorDictBase
from torchrl.data import Categorical, Composite, Unbounded
from torchrl.envs import Compose, InitTracker, TensorDictPrimer, Transform

from .. import keys as K

__all__ = ["RewardInterface", "make_primer_from_specs"]


class RewardInterface(Transform):
    """Copies the environment reward into the graph's reward interface key on every step."""

    def __init__(self, reward_key="reward", out_key=K.LAST_REWARD_KEY):
        super().__init__(in_keys=[reward_key], out_keys=[out_key])

    def _step(self, tensordict: TensorDictBase, next_tensordict: TensorDictBase) -> TensorDictBase:
        next_tensordict.set(self.out_keys[0], next_tensordict.get(self.in_keys[0]))
        return next_tensordict

    def _reset(self, tensordict, tensordict_reset):
        spec = self.parent.full_reward_spec[self.in_keys[0]] if self.parent is not None else None
        shape = (*tensordict_reset.batch_size, 1) if spec is None else spec.shape
        dtype = torch.get_default_dtype() if spec is None else spec.dtype
        tensordict_reset.set(self.out_keys[0], torch.zeros(shape, dtype=dtype, device=tensordict_reset.device))
        return tensordict_reset

    def transform_observation_spec(self, observation_spec):
        reward_spec = self.parent.full_reward_spec[self.in_keys[0]]
        observation_spec[self.out_keys[0]] = Unbounded(shape=reward_spec.shape, dtype=reward_spec.dtype,
                                                       device=reward_spec.device)
        return observation_spec

    def forward(self, tensordict):  # used outside an env (e.g. on stored batches): no-op
        return tensordict


def make_primer_from_specs(carried: dict, dtype: torch.dtype) -> TensorDictPrimer:
    """``carried``: key -> (trailing shape, dtype or None, default)."""
    specs, defaults = {}, {}
    for key, (shape, dt, default) in carried.items():
        dt = dt or dtype
        if dt == torch.bool:
            specs[key] = Categorical(2, shape=shape, dtype=torch.bool)
        else:
            specs[key] = Unbounded(shape=shape, dtype=dt)
        defaults[key] = default
    return TensorDictPrimer(Composite(specs), default_value=defaults, expand_specs=True)


def make_graph_transforms(primer: TensorDictPrimer) -> Compose:
    """``InitTracker`` (``is_init`` opens every gate), the reward interface, then the primer."""
    return Compose(InitTracker(), RewardInterface(), primer)
