"""Typed configs: one dataclass per component's settings, and the validation of a run's config.

:func:`validate` checks a composed or loaded run config (unknown keys by name, types, ranges) and
raises :class:`ConfigError` (a ``ValueError`` with ``.key``); :func:`setting` declares a dataclass
field with its allowed values; :func:`coerce` turns a dict of settings into the dataclass, as the
experiment factories do.  ``hcgl_torchrl.config.store`` registers the dataclasses in Hydra's
ConfigStore (docs/train.md, "Config keys and their checks").
"""
from .fields import ConfigError, check, coerce, setting

__all__ = ["ConfigError", "setting", "check", "coerce", "validate"]


def __getattr__(name):
    # imported on first use: the experiments' modules import .fields, and .validation imports them back
    if name == "validate":
        from .validation import validate

        return validate
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
