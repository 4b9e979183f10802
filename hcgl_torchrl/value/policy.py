"""The policy side of a value-based control block: block state ``[R, E, d]`` -> action index.

:class:`QPolicy` shares its Q-network with the learner (the same ``nn.Module``, so every gradient
or Q(lambda) update is seen at the next decision) and returns what a
:class:`~hcgl_torchrl.blocks.ControlBlock` with a discrete output expects: the chosen action index
as a float ``[R, E, 1]``.  The block evaluates it every cycle and keeps it only where it decides.
:meth:`QPolicy.td_module` gives the TorchRL form of the same policy (``QValueActor`` followed by
the exploration module) for use with TorchRL collectors on ``observation``.
"""
from __future__ import annotations

import torch
from tensordict.nn import TensorDictSequential
from torch import nn
from torchrl.data import Categorical
from torchrl.modules import QValueActor

from .exploration import GreedyModule

__all__ = ["QPolicy"]


class QPolicy(nn.Module):
    """``x -> select(Q(x, .))`` as float ``[..., 1]``; ``exploration`` defaults to greedy."""

    def __init__(self, qnet: nn.Module, n_actions: int, exploration: nn.Module | None = None,
                 in_dim: int | None = None):
        super().__init__()
        self.qnet, self.n_actions = qnet, int(n_actions)
        self.exploration = exploration if exploration is not None else GreedyModule()
        self.in_dim, self.out_dim = in_dim, 1   # read by ControlBlock (no dry run needed)

    @torch.no_grad()
    def forward(self, x: torch.Tensor) -> torch.Tensor:
        q = self.qnet(x)
        return self.exploration.select(q).unsqueeze(-1).to(x.dtype if x.is_floating_point() else q.dtype)

    def td_module(self, in_key="observation") -> TensorDictSequential:
        """``QValueActor(qnet)`` then the exploration module: reads ``in_key``, writes
        ``action_value``, ``chosen_action_value`` and a categorical ``action``."""
        actor = QValueActor(self.qnet, in_keys=[in_key], spec=Categorical(self.n_actions),
                            action_space="categorical")
        return TensorDictSequential(actor, self.exploration)
