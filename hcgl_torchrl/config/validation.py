"""``validate(cfg)``: every check a run's config gets before anything is built or written.

1. The top-level keys against :class:`~hcgl_torchrl.config.schema.RunConfig` (unknown keys by name,
   types, ranges; ``trainer`` and ``logger`` and the flat ``learner`` group in turn); ``device`` names
   a device this machine has (:func:`hcgl_torchrl.runtime.device.resolve_device`).
2. ``env`` and ``agent`` against their ``_target_``: the factory must import and accept the keys
   train passes and the group's own keys (:func:`hcgl_torchrl.runtime.contract._factory`); a key
   whose parameter is annotated with a settings dataclass (``high: ShipHigh | dict | None``) is
   checked against that dataclass, one annotated ``int`` / ``float`` / ``bool`` / ``str`` against its
   type; an env class taking ``**kwargs`` into a ``params`` dataclass has its extra keys checked
   against that dataclass's fields.  A user's factory gets the same checks by annotating.
3. ``irl`` (the IRL experiments) by :func:`irl.experiments.check_irl_config`.

It works on a config composed by Hydra and on one loaded from a run directory's ``config.yaml``.
"""
from __future__ import annotations

import dataclasses
import inspect
import typing
from collections.abc import Mapping

from omegaconf import DictConfig, OmegaConf
from omegaconf.errors import MissingMandatoryValue, OmegaConfBaseException

from .fields import ConfigError, _dataclass_in, check, check_value, unknown_key
from ..runtime.shards import check_shard
from .schema import RunConfig

__all__ = ["validate", "check_factory"]

#: Keyword arguments train passes to each group's factory (the env contract, docs/train.md).
PASSED = {"env": ("batch_size", "seed", "dtype", "device"), "agent": ("runs", "seed")}


def _plain(cfg) -> dict:
    try:
        return OmegaConf.to_container(cfg, resolve=True, throw_on_missing=True) if isinstance(cfg, DictConfig) \
            else dict(cfg)
    except MissingMandatoryValue as e:
        key = getattr(e, "full_key", "") or "?"
        raise ConfigError(key, f"config key `{key}` is missing: set {key}=<value>") from None
    except OmegaConfBaseException as e:
        key = getattr(e, "full_key", "") or "?"
        msg = str(e).splitlines()[0]
        raise ConfigError(key, f"config key `{key}` cannot be resolved: {msg}") from None


def validate(cfg: DictConfig | Mapping) -> None:
    """Raise :class:`~hcgl_torchrl.config.ConfigError` (a ``ValueError`` with ``.key``) at the first
    key of ``cfg`` that is unknown, of the wrong type or out of range; one line, naming the key."""
    c = _plain(cfg)
    check(RunConfig, c, "", partial=False)
    check_shard(c)
    from ..runtime.device import resolve_device

    resolve_device(c.get("device", "cpu"))     # a CUDA request without CUDA stops here, before anything is built
    if c.get("irl") is not None:
        from irl.experiments import check_irl_config

        try:
            check_irl_config(c["irl"])
        except ConfigError:
            raise
        except ValueError as e:          # irl's checks name the key in backquotes
            key = str(e).split("`")[1] if str(e).count("`") >= 2 else "irl"
            raise ConfigError(key, str(e)) from None
        return
    for group in ("env", "agent"):
        check_factory(c, group)


def _hints(fn) -> dict:
    try:
        return typing.get_type_hints(fn.__init__ if inspect.isclass(fn) else fn)
    except Exception:   # noqa: BLE001 -- an annotation that does not evaluate: no typed checks
        return {}


def check_factory(c: dict, group: str) -> None:
    """Step 2 of the module docstring for ``c[group]`` (a plain dict)."""
    from ..runtime.contract import _factory, _locate

    node = c.get(group)
    if not isinstance(node, Mapping):
        raise ConfigError(group, f"config group `{group}` = {node!r} is not a mapping with a `_target_`: pick one "
                                 f"with `{group}=<name>` or set `{group}: {{_target_: mymodule.make_{group}}}`")
    passed = {k: "..." for k in PASSED[group] if not (k == "dtype" and c.get("dtype") is None)
              and not (k == "device" and c.get("device", "cpu") == "cpu")}
    try:
        _factory(OmegaConf.create({group: node}), group, passed)
    except ValueError as e:
        raise ConfigError(group, str(e)) from None
    fn = _locate(node["_target_"])
    params = _params(fn)
    if params is None:
        return
    hints = _hints(fn)
    extra = {}
    for k, v in node.items():
        if str(k).startswith("_"):
            continue
        key = f"{group}.{k}"
        if k not in params:
            extra[k] = v
            continue
        tp = hints.get(k)
        sub = _dataclass_in(tp) if tp is not None else None
        if sub is not None and isinstance(v, Mapping):
            check(sub, v, key, partial=False)
        elif tp in (int, float, bool, str) or (sub is None and _simple_optional(tp)):
            check_value(key, tp, {}, v)
    if extra and inspect.isclass(fn):
        for base in fn.__mro__:       # a subclass passing **kwargs on: the class whose __init__ takes params
            bp = _params(base)
            if bp is not None and "params" in bp:
                _check_params_kwargs(group, extra, {**bp, **params}, {**_hints(base), **hints})
                break


def _params(fn):
    """The parameters of a factory; a class's are its ``__init__``'s without ``self`` (a metaclass's
    ``__call__`` may hide them from ``inspect.signature(cls)``)."""
    try:
        if inspect.isclass(fn):
            return dict(list(inspect.signature(fn.__init__).parameters.items())[1:])
        return dict(inspect.signature(fn).parameters)
    except (TypeError, ValueError):
        return None


def _simple_optional(tp) -> bool:
    args = typing.get_args(tp)
    return bool(args) and type(None) in args and all(a in (int, float, bool, str, type(None)) for a in args)


def _check_params_kwargs(group: str, extra: dict, params, hints) -> None:
    """Keys an env class takes through ``**kwargs`` into its ``params`` dataclass: each must be a field."""
    p = params.get("params")
    cls = _dataclass_in(hints.get("params")) if p is not None else None
    if cls is None:
        return
    fields = {f.name: f for f in dataclasses.fields(cls)}
    own = typing.get_type_hints(cls)
    known = [n for n in params if params[n].kind is not params[n].VAR_KEYWORD and n != "params"] + list(fields)
    for k, v in extra.items():
        if k not in fields:
            raise unknown_key(group, k, known)
        if own.get(k) in (int, float, bool, str):
            check_value(f"{group}.{k}", own[k], {}, v)
