"""The settings dataclasses as Hydra ``ConfigStore`` entries, so that a group file of ``conf/`` holds
only its ``_target_`` and the values that differ from the dataclass defaults.

Each entry is named ``hcgl_schema/<group>/<name>`` and is pulled into a group file by its defaults
list (``- /hcgl_schema/agent/ship_steering_hcgl@_here_``).  An agent entry is made from its
factory's signature: a parameter annotated with a settings dataclass becomes that dataclass's
typed node (OmegaConf then rejects a wrongly typed value or an unknown key in a YAML file at
composition), one with a plain default becomes that value.  :func:`register` runs on import of
:mod:`hcgl_torchrl.train` (and of this module): compose with Hydra's API after importing either.
"""
from __future__ import annotations

import importlib
import inspect

from hydra.core.config_store import ConfigStore

from .fields import _dataclass_in
from .validation import _hints

__all__ = ["AGENTS", "register", "factory_node"]

#: ``hcgl_schema/agent/<name>`` -> the factory it describes.  A parameter its group file sets by an
#: interpolation of another group (``high: ${high}``, ``learner: ${learner}``) is left out: that group
#: has its own schema entry, and OmegaConf cannot merge an interpolation into a typed node.
AGENTS = {
    "ship_steering_hcgl": "hcgl_torchrl.experiments.ship_steering.hcgl_agent",
    "ship_steering_fixed": "hcgl_torchrl.experiments.ship_steering.fixed_agent",
    "flat": ("hcgl_torchrl.experiments.flat.flat_agent", "learner"),
    "prey_predator_hcgl": ("hcgl_torchrl.experiments.prey_predator.hcgl_agent", "high"),
    "prey_predator_follow": "hcgl_torchrl.experiments.prey_predator.follow_agent",
    "ghavamzadeh": "hcgl_torchrl.experiments.ghavamzadeh.ghavamzadeh_agent",
    "segway_hcgl": "hcgl_torchrl.experiments.segway.hcgl_agent",
    "segway_flat": "hcgl_torchrl.experiments.segway.flat_agent",
}
_SKIP = ("runs", "seed")   # passed by train, not config keys


def _resolve(path: str):
    mod, name = path.rsplit(".", 1)
    return getattr(importlib.import_module(mod), name)


def factory_node(fn, exclude=()) -> dict:
    """The config node of a factory: its settings dataclasses and plain defaults, by parameter name
    (but those in ``exclude``)."""
    hints = _hints(fn)
    node = {}
    for name, p in inspect.signature(fn).parameters.items():
        if name in _SKIP or name in exclude or p.kind in (p.VAR_POSITIONAL, p.VAR_KEYWORD):
            continue
        sub = _dataclass_in(hints.get(name))
        if sub is not None:
            node[name] = sub
        elif p.default is not p.empty and isinstance(p.default, (bool, int, float, str, tuple, list, type(None))):
            node[name] = list(p.default) if isinstance(p.default, tuple) else p.default
    return node


def register() -> None:
    """Store every entry (idempotent)."""
    from ..experiments.flat import FlatLearner
    from ..experiments.prey_predator import PreyHigh

    cs = ConfigStore.instance()
    for name, entry in AGENTS.items():
        path, *exclude = (entry,) if isinstance(entry, str) else entry
        cs.store(group="hcgl_schema/agent", name=name, node=factory_node(_resolve(path), exclude))
    cs.store(group="hcgl_schema/high", name="prey_predator", node=PreyHigh)
    cs.store(group="hcgl_schema/learner", name="flat", node=FlatLearner)


register()
