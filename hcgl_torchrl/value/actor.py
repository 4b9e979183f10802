"""``StackedQValueActor``: TorchRL's ``QValueActor`` contract in one ``TensorDictModuleBase``.

Reads ``observation`` ``[*B, d]`` and writes ``action_value`` ``[*B, A]``, the greedy categorical
``action`` ``[*B]`` and ``chosen_action_value`` ``[*B, 1]`` — exactly what
``QValueActor(net, spec=Categorical(A), action_space="categorical")`` writes (checked by a test) —
without the ``TensorDictSequential(TensorDictModule(net), QValueModule)`` dispatch, a fixed cost on
every ``DQNLoss`` call that is a visible part of a prey-predator update (``python -m bench.value``;
docs/value.md, "Performance").  ``DQNLoss`` uses it as its value network; the block policy's TorchRL form
(:meth:`QPolicy.td_module`) keeps the genuine ``QValueActor``.  The greedy action and its value come
from ``QValueModule``'s own helpers (private; a public ``QValueModule`` on untested versions:
:func:`hcgl_torchrl._compat.greedy_categorical`).
"""
from __future__ import annotations

from tensordict.nn import TensorDictModuleBase
from torch import nn

from .. import _compat as compat

__all__ = ["StackedQValueActor"]


class StackedQValueActor(TensorDictModuleBase):
    def __init__(self, qnet: nn.Module, in_key="observation", action_value_key="action_value",
                 action_key="action", chosen_key="chosen_action_value"):
        self.in_keys = [in_key]
        self.out_keys = [action_value_key, action_key, chosen_key]
        super().__init__()
        self.qnet = qnet

    def forward(self, tensordict):
        q = self.qnet(tensordict.get(self.in_keys[0]))
        a, chosen = compat.greedy_categorical(q)
        for key, v in zip(self.out_keys, (q, a, chosen)):
            tensordict.set(key, v)
        return tensordict
