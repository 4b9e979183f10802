"""Tensordict key conventions of the control graph (docs/graph.md, "Keys").

A block named ``b`` writes its output to ``("hcgl", b, "out")``, raises its alarm into
``("next", "hcgl", b, "alarm")`` (so that at the root of the following cycle ``("hcgl", b, "alarm")``
is the alarm *received*) and keeps its carried state under ``("hcgl", b, "state", ...)``: the root
holds the value at the start of the cycle and ``("next", ...)`` the value at its end, as TorchRL's
recurrent modules do.  The three environment interfaces of thesis §4.1.1 are ``observation`` (state;
``("hcgl", "env", "state")`` when ``compile``'s ``observation_key`` is a list of keys or a non-vector entry,
see :mod:`~hcgl_torchrl.graph.observation`),
``("hcgl", "env", "reward")`` (the last reward, copied by :class:`~hcgl_torchrl.graph.transforms.RewardInterface`)
and ``("hcgl", "env", "action")`` (the last applied action).
"""
from __future__ import annotations

ROOT = "hcgl"
STATE = "state"    # name of the state interface
ACTION = "action"  # name of the action interface
REWARD = "reward"  # name of the reward interface
INTERFACES = (STATE, ACTION, REWARD)

OBSERVATION_KEY = "observation"
STATE_KEY = (ROOT, "env", "state")
"""The state interface when it is assembled from several entries (:class:`~hcgl_torchrl.graph.observation.StateInterface`)."""
LAST_REWARD_KEY = (ROOT, "env", "reward")
LAST_ACTION_KEY = (ROOT, "env", "action")
IS_INIT_KEY = "is_init"
WAVE_IDLE_KEY = "wave_idle"
"""Synchronous waves (:mod:`hcgl_torchrl.runtime.waves`): True on an idle step, which is no episode's."""
TERMINAL_FLAG_KEY = (ROOT, "_terminal_cycle")


def out_key(block: str) -> tuple:
    return (ROOT, block, "out")


def alarm_key(block: str) -> tuple:
    return (ROOT, block, "alarm")


def state_key(block: str, *name: str) -> tuple:
    return (ROOT, block, "state", *name)


def record_key(block: str, name: str) -> tuple:
    """Per-cycle records a learner reads back (``in``, ``decision``): root only, not carried."""
    return (ROOT, block, name)


def nxt(key) -> tuple:
    return ("next", *key) if isinstance(key, tuple) else ("next", key)
