"""Action selection over ``action_value`` (thesis §3.7): greedy, epsilon-greedy, Boltzmann.

TensorDictModules in the style of TorchRL's ``EGreedyModule``: they read ``"action_value"``
``[*B, A]`` and write the categorical ``"action"`` ``[*B]`` (int64), so they compose after a
``QValueActor`` in a ``TensorDictSequential``; :meth:`select` is the same on a plain tensor (what
:class:`~hcgl_torchrl.value.policy.QPolicy` calls every control cycle).  Departures from TorchRL:

* every draw comes from the module's own seeded ``torch.Generator`` (saved in its ``state_dict``);
* the exploration parameter is per run: a ``[R]`` counter ``t`` (advanced by the learner with
  :meth:`step`) through a :mod:`~hcgl_torchrl.value.schedules` schedule, broadcast over the leading
  run dimension of ``action_value``;
* TorchRL has no Boltzmann module; :class:`BoltzmannModule` samples ``pi(u|x) ∝ exp(Q(x,u)/tau)``
  by inverse CDF on one uniform per row.

Like TorchRL's modules they act greedily when ``exploration_type()`` is ``DETERMINISTIC`` or ``MODE``
(``with set_exploration_type(ExplorationType.DETERMINISTIC): ...``), and explore otherwise.
"""
from __future__ import annotations

import torch
from tensordict.nn import TensorDictModuleBase
from torchrl.envs.utils import ExplorationType, exploration_type

from .schedules import Constant, Schedule

__all__ = ["GreedyModule", "EpsilonGreedyModule", "BoltzmannModule", "exploring"]


def exploring() -> bool:
    """TorchRL's convention: explore unless the exploration type is DETERMINISTIC or MODE."""
    return exploration_type() not in (ExplorationType.DETERMINISTIC, ExplorationType.MODE)


class GreedyModule(TensorDictModuleBase):
    """``argmax_u Q(x, u)`` (first maximum on ties)."""

    def __init__(self, action_value_key="action_value", action_key="action"):
        self.in_keys, self.out_keys = [action_value_key], [action_key]
        super().__init__()

    def select(self, action_value: torch.Tensor) -> torch.Tensor:
        return action_value.argmax(-1)

    def step(self, counts) -> None:
        """Nothing to anneal."""

    def forward(self, tensordict):
        tensordict.set(self.out_keys[0], self.select(tensordict.get(self.in_keys[0])))
        return tensordict


class _ScheduledModule(GreedyModule):
    """Shared machinery: per-run counter, schedule, own generator."""

    def __init__(self, schedule: Schedule, n_runs: int = 1, seed: int = 0,
                 action_value_key="action_value", action_key="action"):
        super().__init__(action_value_key, action_key)
        if not isinstance(schedule, Schedule):
            schedule = Constant(value=float(schedule))
        self.schedule, self.n_runs = schedule, int(n_runs)
        self.register_buffer("t", torch.zeros(self.n_runs, dtype=torch.long))
        self.generator = torch.Generator().manual_seed(int(seed))

    def step(self, counts) -> None:
        """Advance the per-run counters by ``counts[unit]`` (``[R]``) or by a ``[R]`` tensor / int."""
        n = counts[self.schedule.unit] if isinstance(counts, dict) else counts
        self.t += torch.as_tensor(n, dtype=torch.long, device=self.t.device)

    def value(self) -> torch.Tensor:
        """The current parameter per run, ``[R]``."""
        return self.schedule(self.t)

    def _per_row(self, action_value: torch.Tensor) -> torch.Tensor:
        """The per-run parameter shaped to broadcast against ``action_value`` ``[R, *B, A]``."""
        v = self.value().to(action_value.dtype)
        if action_value.ndim >= 2 and action_value.shape[0] == self.n_runs:
            return v.reshape(self.n_runs, *([1] * (action_value.ndim - 1)))
        if self.n_runs == 1:
            return v.reshape([1] * action_value.ndim)
        raise ValueError(f"{type(self).__name__}: action_value of shape {list(action_value.shape)} has no leading "
                         f"run dimension of size {self.n_runs}; pass [R, *B, A] values")

    def _uniform(self, shape, like):
        return torch.rand(shape, generator=self.generator, dtype=like.dtype, device=like.device)

    def get_extra_state(self):
        return {"generator": self.generator.get_state()}

    def set_extra_state(self, state):
        self.generator.set_state(state["generator"])


class EpsilonGreedyModule(_ScheduledModule):
    """Thesis §3.7: ``pi(u|x) = 1 - eps + eps/n`` for the greedy action, ``eps/n`` otherwise."""

    def select(self, action_value):
        greedy = action_value.argmax(-1)
        if not exploring():
            return greedy
        n = action_value.shape[-1]
        eps = self._per_row(action_value)[..., 0]
        u = self._uniform(greedy.shape, action_value)
        rand = (self._uniform(greedy.shape, action_value) * n).long().clamp(max=n - 1)
        return torch.where(u < eps, rand, greedy)


class BoltzmannModule(_ScheduledModule):
    """Thesis §3.7: ``pi(u|x) = exp(Q(x,u)/tau) / sum_u' exp(Q(x,u')/tau)``, ``tau`` from the schedule
    (prey-predator: ``Power(1, 1/5)``, i.e. ``tau(t) = t^(-1/5)``)."""

    def probs(self, action_value: torch.Tensor) -> torch.Tensor:
        return torch.softmax(action_value / self._per_row(action_value), dim=-1)

    def select(self, action_value):
        if not exploring():
            return action_value.argmax(-1)
        cdf = self.probs(action_value).cumsum(-1)
        u = self._uniform(action_value.shape[:-1] + (1,), action_value)
        return (cdf < u).sum(-1).clamp(max=action_value.shape[-1] - 1)
