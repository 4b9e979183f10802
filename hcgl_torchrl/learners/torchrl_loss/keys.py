"""Induced transitions -> the keys a TorchRL loss reads (its ``in_keys``, renamable by ``set_keys``).

=============================  ==================================================================
loss key                       induced field
=============================  ==================================================================
``observation`` (*)            ``state`` (the block's input at the decision)
``action``                     ``action`` (the block output; DQN: the index as int64)
``("next", observation)``      ``next_state`` (next decision, or the terminal cycle)
``("next", "reward")``         ``reward`` (the block's reward edge over the transition)
``("next", "terminated")``     ``terminated``, or ``terminated | local_terminal`` when
                               ``local_terminal="absorbing"`` (no bootstrap)
``("next", "done")``           ``terminated | truncated | local_terminal`` (on-policy batches:
                               also wherever two rows are not consecutive decisions)
``steps_to_next_obs``          ``n_steps`` (``smdp=True``: TD(0) raises gamma to it)
``sample_log_prob`` (**)       ``records["log_prob"]`` (recorded by the policy when it acted)
=============================  ==================================================================

(*) the key the loss's networks read the state from: ``observation_key`` of the learner.
(**) ``loss.tensor_keys.sample_log_prob`` (``action_log_prob`` in TorchRL 0.14).
Keys the loss computes itself (``advantage``, ``value_target``, ``state_value``, ...; anything one
of its networks writes, e.g. DDPG's ``("next", "action")``) are not fed.
"""
from __future__ import annotations

import torch
from tensordict import TensorDictBase

from ...value.transitions import ReplayKeys, to_replay
from .stacking import loss_networks

__all__ = ["loss_replay_keys", "check_loss_keys", "loss_rows"]

_COMPUTED = ("advantage", "value_target", "value", "state_value", "priority", "priority_weight", "state_action_value")


def _tk(loss, name, default):
    return getattr(loss.tensor_keys, name, default) if hasattr(loss, "tensor_keys") else default


def _next(k):
    return ("next", *k) if isinstance(k, tuple) else ("next", k)


def loss_replay_keys(loss, observation_key="observation") -> ReplayKeys:
    """The :class:`ReplayKeys` that write each induced field under the loss's own key."""
    return ReplayKeys(observation=observation_key, action=_tk(loss, "action", "action"),
                      reward=_next(_tk(loss, "reward", "reward")), next_observation=_next(observation_key),
                      done=_next(_tk(loss, "done", "done")), terminated=_next(_tk(loss, "terminated", "terminated")),
                      steps="steps_to_next_obs")


def check_loss_keys(loss, rk: ReplayKeys, log_prob_key=None) -> None:
    """Raise a one-line ``KeyError`` naming the first loss in-key that the induced data cannot feed."""
    fed = {rk.observation, rk.action, rk.reward, rk.next_observation, rk.done, rk.terminated, rk.steps}
    if log_prob_key is not None:
        fed.add(log_prob_key)
    computed = set()
    for name in _COMPUTED:
        k = _tk(loss, name, None)
        if k is not None:
            computed |= {k, _next(k)}
    for name in loss_networks(loss):
        for k in getattr(loss.__dict__[name], "out_keys", []):
            computed |= {k, _next(k)}
    for k in sorted(loss.in_keys, key=lambda k: isinstance(k, tuple) and k[0] == "next"):   # root keys first
        k = k if isinstance(k, str) or len(k) > 1 else k[0]
        if k not in fed and k not in computed:
            raise KeyError(
                f"LossLearner: {type(loss).__name__} reads {k!r} (in loss.in_keys), which the control block's induced "
                f"data does not provide (it feeds the block state as {rk.observation!r}, next state as "
                f"{rk.next_observation!r}, action as {rk.action!r}); build the networks with in_keys=[{rk.observation!r}] "
                f"(or pass observation_key= naming the key they read), or rename the loss's keys with loss.set_keys(...)")


def loss_rows(tr: TensorDictBase, rk: ReplayKeys, *, n_actions=None, smdp=True, local_terminal="absorbing",
              dtype=None, log_prob_key=None) -> TensorDictBase:
    """Replay rows ``[M]`` under the loss's keys (plus ``run``; with ``log_prob_key`` the recorded
    log-probability ``[M]``, and ``env`` / ``t`` / ``n_steps`` for the on-policy ordering)."""
    rows = to_replay(tr, n_actions, "smdp" if smdp else "mdp", local_terminal, dtype, rk=rk)
    if log_prob_key is not None:
        recs = tr.get("records", None)
        if recs is None or "log_prob" not in recs.keys():
            raise KeyError("LossLearner: the induced transitions carry no records['log_prob']; on-policy losses need "
                           "the block's policy to record it (use learner.policy, whose records() declares it)")
        rows.set(log_prob_key, recs.get("log_prob").reshape(-1).to(rows.get(rk.reward).dtype))
        M = tr.batch_size[0]
        rows.set("env", tr.get("batch_index")[:, 1:].reshape(M, -1)[:, 0] if tr.get("batch_index").shape[-1] > 1
                 else torch.zeros(M, dtype=torch.long))
        rows.set("t", tr.get("t").long())
        rows.set("n_steps", tr.get("n_steps").long().reshape(M))
    return rows
