"""Observation layout: which env entries the state interface reads, and ``EnvKey`` data sources.

The state interface ``x`` of thesis §4.1.1 is one vector per environment.  ``compile``'s
``observation_key`` says where it comes from:

* a key (``"observation"``, the default) or a nested tuple key (``("agent", "pos")``);
* a list of keys (the entries of a gymnasium ``Dict`` observation, which TorchRL names by their
  dict keys): the state is the concatenation of those entries **in list order**, the trailing dims
  of each flattened (an entry ``[*B, 2, 3]`` contributes 6 values).

A single key whose entry is already a vector ``[*B, n]`` is read as it is; in every other case a
:class:`StateInterface` module, first in the control cycle, writes the concatenation to
``("hcgl", "env", "state")`` (cast to the graph's dtype), which the blocks then read.

:class:`EnvKey` is a data-edge source that reads one env entry directly, with its full trailing
shape: ``g.data(EnvKey("pixels"), "cnn")`` hands a ``[*B, C, H, W]`` image to the block ``cnn``.
Observation entries are carried from ``("next", key)`` to the root by TorchRL's ``step_mdp``, so an
``EnvKey`` reads the observation of the current cycle, like the state interface.
"""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import torch

from .. import keys as K
from .._compat import td_get, td_set
from ..blocks.base import Block
from ..blocks.function import FunctionBlock
from .errors import GraphError, ShapeMismatchError

__all__ = ["EnvKey", "ObservationKeyError", "StateInterface", "observation_keys", "observation_entry",
           "as_key_list"]


class ObservationKeyError(GraphError):
    """An ``observation_key`` or ``EnvKey`` that names no observation entry of the env."""


def _check_key(key, what):
    if isinstance(key, str) and key:
        return key
    if isinstance(key, tuple) and key and all(isinstance(k, str) and k for k in key):
        return key[0] if len(key) == 1 else key
    raise ValueError(f"{what} must be a key: a non-empty string or a tuple of strings (a nested key such as "
                     f"('agent', 'pos')), got {key!r}")


@dataclass(frozen=True)
class EnvKey:
    """A data-edge source reading the env entry ``key`` (a string or a nested tuple key) directly.

    ``g.data(EnvKey("pixels"), "cnn")``: the block receives the entry with its full trailing shape
    (size from the env's ``observation_spec`` at ``compile``).  A non-vector entry (e.g. ``[C, H, W]``)
    may feed only a ``FunctionBlock`` (which must output a vector, e.g. ``torchrl.modules.ConvNet``).
    """

    key: object

    def __post_init__(self):
        object.__setattr__(self, "key", _check_key(self.key, "EnvKey"))

    def __repr__(self):
        return f"EnvKey({self.key!r})"

    @property
    def label(self) -> str:
        """The key as diagrams show it: ``pixels``, ``agent.pos``."""
        return self.key if isinstance(self.key, str) else ".".join(self.key)


def as_key_list(observation_key) -> list:
    """``observation_key`` (a key, a nested tuple key, or a list of keys) as a list of keys.  A list
    from a config (YAML has no tuples) may name a nested key as a sub-list: ``[[agent, pos], velocity]``."""
    if isinstance(observation_key, (str, tuple)):
        return [_check_key(observation_key, "compile: observation_key")]
    if not isinstance(observation_key, Sequence):      # a list, or an omegaconf ListConfig
        raise ValueError(f"compile: observation_key must be a key, a nested tuple key or a list of keys, got "
                         f"{observation_key!r}")
    if len(observation_key) == 0:
        raise ValueError("compile: observation_key is an empty list; give a key or a list of keys")
    keys = [_check_key(k if isinstance(k, str) else tuple(k), "compile: each entry of observation_key")
            for k in observation_key]
    if len(set(keys)) != len(keys):
        raise ValueError(f"compile: observation_key lists a key twice: {list(observation_key)!r}")
    return keys


def observation_keys(env) -> list:
    """The env's observation entries (leaves; nested keys as tuples), as the error messages list them."""
    return list(env.observation_spec.keys(True, True))


def observation_entry(env, key, where: str, fix: str, env_name: str | None = None):
    """The observation spec of ``key``; an :class:`ObservationKeyError` listing the env's keys if absent."""
    spec = env.observation_spec
    if key in spec.keys(True, True):
        return spec[key]
    raise ObservationKeyError(f"{where}: {key!r} is not an observation entry of the env "
                              f"({env_name or type(env).__name__}); its observation keys are {observation_keys(env)}; "
                              f"{fix}")


class StateInterface(Block):
    """Writes the state interface: the concatenation of ``keys`` in order, each entry's trailing
    dims flattened, cast to ``dtype``; the first module of the control cycle when the state is not a
    single vector entry."""

    kind = "interface"

    def __init__(self, keys, dtype: torch.dtype, state_dim: int | None = None):
        super().__init__(out_dim=state_dim)
        self.keys, self.dtype = list(keys), dtype
        self.name = "env"
        self.in_keys, self.out_keys = list(self.keys), [K.STATE_KEY]

    def forward(self, td):
        B = td.batch_size
        xs = [td_get(td, k).reshape(*B, -1).to(self.dtype) for k in self.keys]
        td_set(td, K.STATE_KEY, xs[0] if len(xs) == 1 else torch.cat(xs, -1))
        return td

    def extra_repr(self) -> str:
        return f"keys={self.keys}, state_dim={self.out_dim}"


@dataclass
class EnvLayout:
    """What ``compile`` needs from the env: the mapped batch, interface sizes, the key the state
    interface is read from (and the module writing it, if any), and the trailing shape of every
    :class:`EnvKey` source (an int for a vector entry, a tuple otherwise)."""

    runs: int | None
    env_batch: torch.Size | None
    state_dim: int | None
    action_dim: int | None
    dtype: torch.dtype
    state_key: object
    state_interface: StateInterface | None
    env_shapes: dict


def _float(dt):
    return dt if dt is not None and dt.is_floating_point else None


def check_env_key_edges(edges) -> None:
    """An ``EnvKey`` is a source only, and raises no alarm."""
    for e in edges:
        if isinstance(e.dst, EnvKey):
            raise GraphError(f"{e}: {e.dst!r} is an env entry, written by the environment only; connect "
                             f"{e.src!r} to a block or to 'action'")
        if isinstance(e.src, EnvKey) and e.kind == "alarm":
            raise GraphError(f"{e}: an env entry raises no alarm; read it with a data edge into a block instead")


def env_layout(env, runs, observation_key, edges, state_dim, action_dim, dtype) -> EnvLayout:
    """Map ``env`` by the runs rule (:func:`~hcgl_torchrl.graph.runs.as_runs_env`) and read the
    sizes of the state interface (``observation_key``), the action interface and every ``EnvKey``."""
    from .runs import as_runs_env

    keys = as_key_list(observation_key)
    sources = list(dict.fromkeys(e.src for e in edges if isinstance(e.src, EnvKey)))
    env_batch, env_shapes, shapes = None, {}, None
    if env is not None:
        name = type(env).__name__
        env = as_runs_env(env, runs)
        env_batch = env.batch_size
        nb = len(env_batch)
        fix = ("pass compile(observation_key=<one of them>), or a list of them to concatenate in order")
        specs = [observation_entry(env, k, "compile: observation_key", fix, name) for k in keys]
        shapes = [tuple(s.shape[nb:]) for s in specs]
        flat = sum(int(torch.Size(s).numel()) for s in shapes)
        state_dim = state_dim or flat
        aspec = env.action_spec
        if action_dim is None:
            if len(aspec.shape) <= nb:
                raise GraphError(f"compile: the env's action spec {type(aspec).__name__} has no trailing dim "
                                 f"(shape {list(aspec.shape)}, batch {list(env_batch)}); the action interface writes "
                                 f"a vector: use one-hot actions (GymEnv(..., categorical_action_encoding=False)) "
                                 f"or give an env whose action has shape [*batch, n]")
            action_dim = int(aspec.shape[-1])
        dtype = dtype or _float(specs[0].dtype) or _float(getattr(aspec, "dtype", None))
        for src in sources:
            spec = observation_entry(env, src.key, f"compile: data source {src!r}", "use EnvKey(<one of them>)", name)
            trail = tuple(spec.shape[nb:])
            env_shapes[src] = int(trail[0]) if len(trail) == 1 else trail
        runs = int(env_batch[0])
    elif sources:
        raise GraphError(f"compile: the graph reads env entries {sources}, whose sizes come from the env's "
                         f"observation_spec; pass compile(env=...)")
    if state_dim is None:
        raise ValueError("compile: give env=... or state_dim=... so that block input sizes can be checked")
    dtype = dtype or torch.get_default_dtype()
    single_vector = len(keys) == 1 and (shapes is None or len(shapes[0]) == 1)
    interface = None if single_vector else StateInterface(keys, dtype, state_dim)
    return EnvLayout(runs, env_batch, state_dim, action_dim, dtype, keys[0] if single_vector else K.STATE_KEY,
                     interface, env_shapes)


def non_vector_out_dim(n, b, srcs, in_dims, dtype) -> int:
    """Output size of a ``FunctionBlock`` fed a non-vector entry (e.g. ``[C, H, W]`` pixels), from a
    dry run on zeros with the ``[1, 1]`` leading dims of an ``[R, E]`` batch, as the block is called."""
    shown = ", ".join(f"{s!r} {list(d) if isinstance(d, tuple) else [d]}" for s, d in zip(srcs, in_dims))
    if not isinstance(b, FunctionBlock):
        raise ShapeMismatchError(f"block {n!r} ({type(b).__name__}) takes vectors, but its inputs have trailing "
                                 f"shapes {shown}; put a FunctionBlock in between that outputs a vector (e.g. "
                                 f"torchrl.modules.ConvNet for [C, H, W] images)")
    if len(srcs) > 1 and not b.split_inputs:
        raise ShapeMismatchError(f"block {n!r}: inputs {shown} cannot be concatenated (one is not a vector); "
                                 f"pass FunctionBlock(fn, split_inputs=True) to receive one tensor per edge")
    if b.out_dim is None:
        xs = [torch.zeros(1, 1, *(d if isinstance(d, tuple) else (d,)), dtype=dtype) for d in in_dims]
        try:
            with torch.no_grad():
                y = b.fn(*xs)
        except Exception as err:  # noqa: BLE001 - report which block failed and why
            raise ShapeMismatchError(f"block {n!r} failed on zeros of shape {[list(x.shape) for x in xs]} (inputs "
                                     f"{shown} with the [R, E] leading dims blocks are called with) ({err}); a "
                                     f"torch.nn conv layer takes one batch dim: use torchrl.modules.ConvNet (any "
                                     f"leading dims) or flatten them in fn") from err
        if y.ndim != 3 or tuple(y.shape[:2]) != (1, 1):
            raise ShapeMismatchError(f"block {n!r} outputs shape {list(y.shape)} on inputs "
                                     f"{[list(x.shape) for x in xs]}; a block output must be a vector [R, E, n]: flatten it in fn (e.g. "
                                     f"torch.nn.Flatten(-3))")
        b.out_dim = int(y.shape[-1])
    return b.out_dim
