"""Induced transitions -> the keys TorchRL's ``DQNLoss`` / TD(0) estimator read.

Read from :class:`~hcgl_torchrl.induced.InducedData` ``transitions`` ``[M]`` (see
:class:`InducedKeys`) and written (see :class:`ReplayKeys`):

==============================  =============================================================
``observation``                 block state at the decision
``action``                      chosen index, int64 ``[M]`` (categorical action space), or the
                                block output ``[M, k]`` as is (``n_actions=None``: continuous)
``("next", "observation")``     block state at the next decision (or the terminal cycle)
``("next", "reward")``          the block's reward edge over the transition ``[M, 1]``
``("next", "terminated")``      no bootstrap: environment ``terminated``, or ``local_terminal``
                                when ``local_terminal="absorbing"``
``("next", "done")``            any episode end (environment or induced)
``steps_to_next_obs``           ``n_steps`` ``[M, 1]`` — SMDP targets only: TorchRL's TD(0)
                                estimator raises gamma to it, giving ``gamma^N`` per transition
``run``                         run index (the buffer's partition)
==============================  =============================================================

Termination (thesis §3.10, §4.1.3): bootstrapping stops only at true absorbing states.  A
*truncated* environment episode (time limit) still bootstraps from its last next state.  A local
terminal (the block's horizon or its locally absorbing predicate) is treated as absorbing by
default — the induced sub-task ended there — or bootstraps like a truncation with
``local_terminal="truncation"`` (right when the block's episodes end only by its horizon).
"""
from __future__ import annotations

from dataclasses import dataclass

import torch
from tensordict import TensorDict, TensorDictBase

__all__ = ["InducedKeys", "ReplayKeys", "to_replay", "action_indices", "TARGETS", "LOCAL_TERMINAL"]

TARGETS = ("smdp", "mdp")
LOCAL_TERMINAL = ("absorbing", "truncation")


@dataclass(frozen=True)
class InducedKeys:
    """Keys read from the induced transitions."""
    state: str = "state"
    action: str = "action"
    reward: str = "reward"
    next_state: str = "next_state"
    terminated: str = "terminated"
    truncated: str = "truncated"
    local_terminal: str = "local_terminal"
    n_steps: str = "n_steps"
    run: str = "run"


@dataclass(frozen=True)
class ReplayKeys:
    """Keys written to the replay buffer (TorchRL's defaults for ``DQNLoss``)."""
    observation: str = "observation"
    action: str = "action"
    reward: tuple = ("next", "reward")
    next_observation: tuple = ("next", "observation")
    done: tuple = ("next", "done")
    terminated: tuple = ("next", "terminated")
    steps: str = "steps_to_next_obs"
    run: str = "run"


def action_indices(action: torch.Tensor, n_actions: int, where: str = "") -> torch.Tensor:
    """A discrete block's induced actions ``[M, 1]`` (the index as a float) as int64 indices ``[M]``;
    refuses another width or an index outside ``[0, n_actions)``, naming ``where`` (the learner)."""
    pre = f"{where}: " if where else ""
    M = action.shape[0]
    a = action.reshape(M, -1)
    if a.shape[-1] != 1:
        raise ValueError(f"{pre}value learners need a discrete block output (one action index); got actions of "
                         f"shape {list(action.shape)}")
    a = a[:, 0].round().long()
    if M and (int(a.min()) < 0 or int(a.max()) >= n_actions):
        raise ValueError(f"{pre}action indices must lie in [0, {n_actions}); got {int(a.min())}..{int(a.max())}")
    return a


def to_replay(tr: TensorDictBase, n_actions: int | None, target: str = "smdp", local_terminal: str = "absorbing",
              dtype: torch.dtype | None = None, ik: InducedKeys = InducedKeys(),
              rk: ReplayKeys = ReplayKeys(), where: str = "") -> TensorDictBase:
    """Convert induced transitions ``[M]`` to replay rows ``[M]`` (see the module docstring); floating
    fields are cast to ``dtype`` (the network's) when given; ``n_actions=None`` keeps the action
    vector (continuous actions, cast to ``dtype``); ``where`` (the learner) prefixes the errors."""
    if target not in TARGETS:
        raise ValueError(f"target must be one of {TARGETS}, got {target!r}")
    if local_terminal not in LOCAL_TERMINAL:
        raise ValueError(f"local_terminal must be one of {LOCAL_TERMINAL}, got {local_terminal!r}")
    M = tr.batch_size[0]
    dtype = dtype or tr.get(ik.reward).dtype
    if n_actions is None:
        a = tr.get(ik.action).reshape(M, -1).to(dtype)
    else:
        a = action_indices(tr.get(ik.action), n_actions, where)
    col = lambda k: tr.get(k).reshape(M, 1)  # noqa: E731
    term, trunc, local = col(ik.terminated).bool(), col(ik.truncated).bool(), col(ik.local_terminal).bool()
    absorbing = term | local if local_terminal == "absorbing" else term
    out = {rk.observation: tr.get(ik.state).to(dtype), rk.action: a, rk.run: tr.get(ik.run).long(),
           rk.next_observation: tr.get(ik.next_state).to(dtype), rk.reward: col(ik.reward).to(dtype),
           rk.terminated: absorbing, rk.done: term | trunc | local}
    if target == "smdp":
        out[rk.steps] = col(ik.n_steps).to(dtype)
    td = TensorDict({}, batch_size=[M])
    for k, v in out.items():
        td.set(k, v)
    return td
