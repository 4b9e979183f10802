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
from .._compat import td_get, td_set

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


class GraphEnvTransform(Transform):
    """``InitTracker`` + :class:`RewardInterface` + the graph's primer, fused into one transform.

    Same keys and values as ``Compose(InitTracker(), RewardInterface(), make_primer_from_specs(...))``
    (a test checks that both give identical rollouts), at a fraction of the per-step and per-reset
    cost: TorchRL's generic transforms walk their specs on every call, which dominated the control
    cycle of small graphs.  ``carried``: key -> (trailing shape, dtype or None, default).
    """

    def __init__(self, carried: dict, dtype: torch.dtype, reward_key="reward"):
        super().__init__(in_keys=[reward_key], out_keys=[K.LAST_REWARD_KEY])
        self.carried = {k: (tuple(s), dt or dtype, d) for k, (s, dt, d) in carried.items()}
        self._template = None

    def _defaults(self, batch_size, device):
        if self._template is None or self._template.batch_size != batch_size:
            from tensordict import TensorDict

            t = TensorDict({}, batch_size=batch_size, device=device)
            for key, (shape, dt, default) in self.carried.items():
                t.set(key, torch.full((*batch_size, *shape), default, dtype=dt, device=device))
            self._template = t
        return self._template.clone()

    def _reset(self, tensordict, tensordict_reset):
        B = tensordict_reset.batch_size
        device = tensordict_reset.device
        reset = tensordict.get("_reset", None) if tensordict is not None else None
        init = torch.ones((*B, 1), dtype=torch.bool, device=device) if reset is None else reset.reshape(*B, 1).clone()
        tensordict_reset.set(K.IS_INIT_KEY, init)
        rspec = self.parent.full_reward_spec[self.in_keys[0]]
        tensordict_reset.set(self.out_keys[0], torch.zeros(rspec.shape, dtype=rspec.dtype, device=device))
        tensordict_reset.update(self._defaults(B, device))
        return tensordict_reset

    def _step(self, tensordict, next_tensordict):
        B = next_tensordict.batch_size
        td_set(next_tensordict, K.IS_INIT_KEY, torch.zeros((*B, 1), dtype=torch.bool, device=next_tensordict.device))
        td_set(next_tensordict, self.out_keys[0], td_get(next_tensordict, self.in_keys[0]))
        for key in self.carried:  # a key the policy did not write is carried unchanged
            if td_get(next_tensordict, key, None) is None:
                td_set(next_tensordict, key, td_get(tensordict, key))
        return next_tensordict

    def reset_values(self) -> dict:
        """What :meth:`_reset` writes in every reset row, as ``key -> (value, dtype)``: ``is_init``
        True, the reward interface 0, each carried key its default (the lean partial reset of
        :class:`~hcgl_torchrl.graph.env.GraphEnv` merges these scalars instead of full tensors)."""
        rspec = self.parent.full_reward_spec[self.in_keys[0]]
        out = {K.IS_INIT_KEY: (True, torch.bool), self.out_keys[0]: (0, rspec.dtype)}
        out.update({key: (default, dt) for key, (_, dt, default) in self.carried.items()})
        return out

    def transform_observation_spec(self, observation_spec):
        B = observation_spec.shape
        device = observation_spec.device
        observation_spec[K.IS_INIT_KEY] = Categorical(2, shape=(*B, 1), dtype=torch.bool, device=device)
        rspec = self.parent.full_reward_spec[self.in_keys[0]]
        observation_spec[self.out_keys[0]] = Unbounded(shape=rspec.shape, dtype=rspec.dtype, device=device)
        for key, (shape, dt, _) in self.carried.items():
            if dt == torch.bool:
                observation_spec[key] = Categorical(2, shape=(*B, *shape), dtype=torch.bool, device=device)
            else:
                observation_spec[key] = Unbounded(shape=(*B, *shape), dtype=dt, device=device)
        return observation_spec

    def forward(self, tensordict):
        return tensordict
