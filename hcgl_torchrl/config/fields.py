"""Typed settings: dataclass fields with their allowed values, and the one checker that reads them.

A component's settings are a dataclass (``ShipHigh``, ``PreyLow``, ...); each field is declared with
:func:`setting`, which keeps the default, a one-line ``help`` and the allowed values (``gt``/``ge``/
``lt``/``le`` bounds, ``choices``, ``length`` of a list) in the field's metadata.  :func:`check`
compares a mapping of settings with the dataclass -- unknown keys by name (with the closest known
one), the type from the annotation, then the metadata -- and raises :class:`ConfigError` with a
one-line message naming the config key, the value and what is allowed.  :func:`coerce` is the same
for the factories' ``high=`` / ``low=`` arguments: a dict (Python callers), None or an instance.
"""
from __future__ import annotations

import copy
import dataclasses
import difflib
import math
import types
import typing
from collections.abc import Mapping
from numbers import Number
from typing import Any

__all__ = ["ConfigError", "setting", "check", "coerce", "check_value", "describe"]


class ConfigError(ValueError):
    """A config value that is unknown, of the wrong type or out of range; ``key`` is its dotted
    config key (``agent.high.fit_every``).  The message is one line: what, where, what is allowed."""

    def __init__(self, key: str, message: str):
        super().__init__(message)
        self.key = key


def setting(default=dataclasses.MISSING, *, help: str = "", gt=None, ge=None, lt=None, le=None,  # noqa: A002
            choices=None, length=None, type=None, nonempty=None,  # noqa: A002
            default_factory=dataclasses.MISSING):
    """A dataclass field with its allowed values (read by :func:`check`).  A list or dict default is
    copied per instance (no ``default_factory`` needed).  ``type``: the type :func:`check` reads where
    the annotation is ``Any`` for OmegaConf (which has no unions), e.g. ``float | list[float]``;
    ``nonempty``: a string or list must not be empty."""
    if isinstance(default, (list, dict)):
        default_factory, default = _copier(default), dataclasses.MISSING
    meta = {k: v for k, v in dict(help=help, gt=gt, ge=ge, lt=lt, le=le, choices=choices, length=length,
                                   type=type, nonempty=nonempty).items() if v is not None and v != ""}
    meta["help"] = help
    return dataclasses.field(default=default, default_factory=default_factory, metadata=meta)


def _copier(value):
    return lambda: copy.deepcopy(value)


def _is_num(v) -> bool:
    return isinstance(v, Number) and not isinstance(v, bool) and math.isfinite(float(v))


def _args(tp):
    return typing.get_args(tp)


def _origin(tp):
    o = typing.get_origin(tp)
    return typing.Union if o is types.UnionType else o


def _type_ok(tp, v) -> bool:
    if tp is Any or tp is object:
        return True
    if tp is type(None):
        return v is None
    if dataclasses.is_dataclass(tp):
        return isinstance(v, (Mapping, tp))
    o = _origin(tp)
    if o is typing.Union:
        return any(_type_ok(a, v) for a in _args(tp))
    if o in (list, tuple, typing.Sequence) or tp in (list, tuple):
        if not isinstance(v, (list, tuple)):
            return False
        a = _args(tp)
        inner = a[0] if a else Any
        return all(_type_ok(inner, x) for x in v)
    if o in (dict, Mapping) or tp in (dict, Mapping):
        return isinstance(v, Mapping)
    if tp is bool:
        return isinstance(v, bool)
    if tp is int:
        return isinstance(v, int) and not isinstance(v, bool)
    if tp is float:
        return _is_num(v)
    if tp is str:
        return isinstance(v, str)
    return True   # an annotation this checker does not read: the factory checks it


def describe(tp) -> str:
    """The annotation in words (``a positive int`` is added by the metadata)."""
    if tp is type(None):
        return "null"
    if dataclasses.is_dataclass(tp):
        return f"a mapping of {tp.__name__} fields"
    o = _origin(tp)
    if o is typing.Union:
        return " or ".join(describe(a) for a in _args(tp))
    if o in (list, tuple) or tp in (list, tuple):
        a = _args(tp)
        if not a or a[0] is Any:
            return "a list"
        inner = describe(a[0]).removeprefix("a ").removeprefix("an ")
        return f"a list of {inner}s" if " " not in inner else f"a list of ({inner})"
    if o is dict or tp is dict:
        return "a mapping"
    return {bool: "true or false", int: "an int", float: "a number", str: "a string"}.get(tp, str(tp))


def _bounds_text(meta) -> str:
    parts = [f"{op} {meta[k]}" for k, op in (("gt", ">"), ("ge", ">="), ("lt", "<"), ("le", "<=")) if k in meta]
    return " and ".join(parts)


def _allowed(tp, meta) -> str:
    if "choices" in meta:
        return "one of " + ", ".join("null" if c is None else str(c) for c in meta["choices"])
    text = describe(tp)
    b = _bounds_text(meta)
    if b:
        text += f" {b}" if "list" not in text else f" (each {b})"
    if "length" in meta:
        text += f" of length {meta['length']}"
    if meta.get("nonempty"):
        text = "non-empty " + text.removeprefix("a ").removeprefix("an ")
        text = text.replace(" or a list", " or a non-empty list")
    return text


def _in_bounds(meta, v) -> bool:
    vals = v if isinstance(v, (list, tuple)) else [v]
    for x in vals:
        if not _is_num(x):
            continue
        if ("gt" in meta and not x > meta["gt"]) or ("ge" in meta and not x >= meta["ge"]) or \
                ("lt" in meta and not x < meta["lt"]) or ("le" in meta and not x <= meta["le"]):
            return False
    return True


def check_value(key: str, tp, meta: Mapping, v, help: str = "") -> None:  # noqa: A002
    """Raise :class:`ConfigError` unless ``v`` has the type ``tp`` and the allowed values of ``meta``."""
    ok = _type_ok(tp, v)
    if ok and v is not None:
        if "choices" in meta:
            ok = v in meta["choices"]
        elif "length" in meta and isinstance(v, (list, tuple)):
            ok = len(v) == meta["length"]
        ok = ok and _in_bounds(meta, v)
        if meta.get("nonempty"):
            ok = ok and len(v) > 0 and all(x != "" for x in (v if isinstance(v, (list, tuple)) else [v]))
    if not ok:
        hint = f" ({help})" if help else ""
        raise ConfigError(key, f"config key `{key}` = {v!r} is not allowed: expected {_allowed(tp, meta)}{hint}")


def _hints(cls) -> dict:
    return typing.get_type_hints(cls)


def unknown_key(where: str, key: str, known) -> ConfigError:
    """The error of a key that ``where`` does not have: the closest known key, and all of them."""
    known = sorted(known)
    close = difflib.get_close_matches(str(key), known, n=1)
    hint = f"did you mean `{close[0]}`? " if close else ""
    name = f"{where}.{key}" if where else str(key)
    return ConfigError(name, f"config key `{name}` is unknown: {hint}{where or 'the config'} has {', '.join(known)}")


def check(cls, node: Mapping, where: str, *, partial: bool = True) -> dict:
    """Check the mapping ``node`` (the config at key ``where``) against the dataclass ``cls`` and return
    it as a plain dict, nested dataclass fields checked in turn.  ``partial``: missing fields take
    the dataclass's defaults (False: a field without a default must be given)."""
    fields = {f.name: f for f in dataclasses.fields(cls)}
    hints = _hints(cls)
    out = {}
    for k, v in node.items():
        if k not in fields:
            raise unknown_key(where, k, fields)
        f, key = fields[k], f"{where}.{k}" if where else k
        tp = f.metadata.get("type", hints[k])
        sub = _dataclass_in(tp)
        if sub is not None and isinstance(v, Mapping):
            out[k] = check(sub, v, key)
            continue
        check_value(key, tp, f.metadata, v, f.metadata.get("help", ""))
        out[k] = v
    if not partial:
        for k, f in fields.items():
            if k not in node and f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
                name = f"{where}.{k}" if where else k
                raise ConfigError(name, f"config key `{name}` is missing: expected "
                                        f"{_allowed(f.metadata.get('type', hints[k]), f.metadata)}")
    return out


def _dataclass_in(tp):
    """The dataclass an annotation names (``X``, ``X | dict | None``), or None."""
    if dataclasses.is_dataclass(tp):
        return tp
    if _origin(tp) is typing.Union:
        for a in _args(tp):
            if dataclasses.is_dataclass(a):
                return a
    return None


def coerce(cls, value, where: str):
    """``value`` as an instance of the dataclass ``cls``: None gives the defaults, a mapping is
    checked by :func:`check` (unknown keys, types and ranges fail with :class:`ConfigError` naming
    ``where.<key>``), an instance is checked field by field."""
    if value is None:
        return cls()
    if isinstance(value, cls):
        check(cls, {f.name: getattr(value, f.name) for f in dataclasses.fields(cls)}, where)
        return value
    if not isinstance(value, Mapping):
        raise ConfigError(where, f"config key `{where}` = {value!r} is not allowed: expected a mapping of "
                                 f"{cls.__name__} fields ({', '.join(f.name for f in dataclasses.fields(cls))})")
    checked = check(cls, value, where, partial=False)
    hints = _hints(cls)
    kw = {}
    for k, v in checked.items():
        sub = _dataclass_in(hints[k])
        kw[k] = coerce(sub, v, f"{where}.{k}") if sub is not None and isinstance(v, Mapping) else v
    return cls(**kw)
