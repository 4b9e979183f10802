"""The state of live objects (env, compiled agent) as plain data, and its restoration into objects
rebuilt from the run's config: what a checkpoint holds instead of pickled objects.

:func:`state_of` walks an object graph -- attributes of any object, dict, list and tuple items,
nn.Modules' parameters and buffers -- and keeps what training changes: tensors, generator states
(torch and numpy), numpy arrays and scalars, numbers, strings, TensorDicts and optimizer state dicts.
Dict entries keyed by anything but plain data (a dtype, a device) are caches and are not kept, nor
is an attribute named ``_cache`` (TorchRL's env and loss caches: a loss caches detached views of its
parameters, which a copy would freeze).  Code (functions, methods, classes, modules), specs, dtypes, devices, weak references and locks are
not kept: they come from the config, which rebuilds every object.  An object met twice is kept once
and referred to by its first path, so sharing (a policy held by its block and its learner) survives.
The result holds only tensors and Python containers of primitives, so ``torch.load(...,
weights_only=True)`` reads it: a checkpoint never unpickles a class, and renaming one or changing a
default does not break a run directory.

:func:`load_state` writes such a state into freshly built objects, in place where it can (a
parameter keeps its identity, so an optimizer still holds it), and raises
:class:`StateMismatchError` naming the first path where the two disagree (another class, another
shape, a missing object).  An attribute holding an object that the saved object made while running
and the rebuilt one lacks (a transform's parent env, a cache) is left to be made again on use.
"""
from __future__ import annotations

import enum
import functools
import types
import weakref

import numpy as np
import torch

__all__ = ["state_of", "load_state", "StateMismatchError"]


class StateMismatchError(ValueError):
    """The saved state does not fit the object it is loaded into; ``path`` says where."""

    def __init__(self, path: str, what: str):
        super().__init__(f"at {path}: {what}")
        self.path, self.what = path, what


_SKIP = object()   # not state: the rebuilt object keeps its own
_CODE = (types.FunctionType, types.BuiltinFunctionType, types.MethodType, types.BuiltinMethodType,
         types.MethodWrapperType, types.WrapperDescriptorType, type, types.ModuleType, functools.partial,
         weakref.ReferenceType, weakref.ProxyType, property, torch.dtype, torch.device, torch.Size, np.dtype)
_NOT_STATE_MODULES = ("multiprocessing", "threading", "_thread", "mmap", "logging", "io", "_io")


def _spec_types() -> tuple:
    from torchrl.data import TensorSpec

    return (TensorSpec,)


def _skipped(o) -> bool:
    if isinstance(o, _CODE) or isinstance(o, _spec_types()):
        return True
    mod = type(o).__module__.split(".")[0]
    return mod in _NOT_STATE_MODULES


def _attrs(o) -> dict | None:
    """The attributes that make ``o``'s state: its ``__getstate__`` where its class defines one that
    returns a dict (a class's own say on what is state), else its ``__dict__``."""
    return _attrs_and_source(o)[0]


def _attrs_and_source(o) -> tuple[dict | None, bool]:
    """:func:`_attrs` and whether they come from ``__getstate__`` (then they may be copies: loading
    assigns every value instead of writing into them)."""
    getstate = getattr(type(o), "__getstate__", None)
    if getstate not in (None, object.__getstate__, torch.nn.Module.__getstate__):
        st = o.__getstate__()
        if isinstance(st, dict):
            return st, True
    return getattr(o, "__dict__", None), False


def state_of(obj) -> object:
    """``obj``'s state as plain data (module docstring); ``obj`` is any object, usually a dict of them."""
    from tensordict import TensorDictBase

    memo: dict[int, str] = {}
    alive: list = []    # keeps every walked object alive, so no id is reused during the walk

    def enc(o, path):
        if o is None or type(o) in (bool, int, float, str):   # exact types: an Enum member is config
            return o
        if _skipped(o):
            return _SKIP
        if id(o) in memo:
            return {"__ref__": memo[id(o)]}
        memo[id(o)] = path
        alive.append(o)
        out = _enc_new(o, path)
        if out is _SKIP:
            del memo[id(o)]    # met again, it is skipped again (not a reference to nothing)
        return out

    def _enc_new(o, path):
        if isinstance(o, torch.Tensor):
            return o.detach().clone()
        if isinstance(o, torch.Generator):
            return {"__generator__": o.get_state()}
        if isinstance(o, np.random.Generator):
            return {"__np_generator__": o.bit_generator.state}
        if isinstance(o, np.ndarray):
            return {"__ndarray__": torch.from_numpy(np.array(o, copy=True))} if o.dtype != object else _SKIP
        if isinstance(o, np.generic):
            return {"__npscalar__": torch.from_numpy(np.array(o))}
        if isinstance(o, torch.optim.Optimizer):
            return {"__state_dict__": enc(o.state_dict(), path + ".state_dict()")}
        if isinstance(o, TensorDictBase) and not isinstance(o, torch.nn.Module):
            return {"__td__": {k: v.detach().clone() for k, v in o.items(True, True)},
                    "batch_size": list(o.batch_size)}
        if isinstance(o, dict):
            items = []
            for k, v in o.items():
                if not _plain_key(k):   # keyed by dtype, device, object: a cache, rebuilt on use
                    continue
                e = enc(v, f"{path}[{k!r}]")
                if e is not _SKIP:
                    items.append([k, e])
            return {"__dict__": items}
        if isinstance(o, (list, tuple)):
            out = [enc(v, f"{path}[{i}]") for i, v in enumerate(o)]
            return {"__tuple__" if isinstance(o, tuple) else "__list__": [{"__skip__": 1} if e is _SKIP else e
                                                                           for e in out]}
        if isinstance(o, enum.Enum):
            return _SKIP
        if isinstance(o, (set, frozenset)):
            return {"__set__": sorted(o, key=repr)} if all(_plain_key(v) for v in o) else _SKIP
        attrs = _attrs(o)
        if attrs is None:
            return _SKIP
        kept = {}
        for k, v in attrs.items():
            if k == "_cache":   # EnvBase's and TorchRL losses' caches (detached views of parameters): rebuilt on use
                continue
            e = enc(v, f"{path}.{k}")
            if e is not _SKIP:
                kept[k] = e
        return {"__object__": _cls(o), "attrs": kept}

    return enc(obj, "")


def _plain_key(k) -> bool:
    return k is None or type(k) in (bool, int, float, str) or (isinstance(k, tuple) and all(map(_plain_key, k)))


def _cls(o) -> str:
    return f"{type(o).__module__}.{type(o).__qualname__}"


def load_state(obj, state) -> object:
    """Write ``state`` (from :func:`state_of`) into ``obj``, an object built as the saved one was;
    returns ``obj`` (or its replacement where a value could not be updated in place, e.g. a
    number at the top)."""
    loaded: dict[str, object] = {}

    def dec(fresh, saved, path):
        if saved is None or isinstance(saved, (bool, int, float, str)):
            return saved
        if isinstance(saved, torch.Tensor):
            out = _tensor(fresh, saved, path)
            loaded[path] = out
            return out
        tag = next(iter(saved)) if isinstance(saved, dict) and saved else None
        if tag == "__ref__":
            # not loaded: an object created while running that the rebuilt one lacks (below)
            return loaded.get(saved["__ref__"], fresh)
        if tag == "__skip__":
            return fresh
        if fresh is not None:
            loaded[path] = fresh    # a cycle back to this object, met while loading its contents
        out = _decode(fresh, saved, tag, path, dec, loaded)
        loaded[path] = out
        return out

    return dec(obj, state, "")


def _tensor(fresh, saved: torch.Tensor, path: str):
    if isinstance(fresh, torch.Tensor) and fresh.shape == saved.shape and fresh.dtype == saved.dtype:
        if 0 not in fresh.stride() or fresh.numel() <= 1:
            with torch.no_grad():
                fresh.copy_(saved)
            return fresh
    if isinstance(fresh, torch.nn.Parameter):
        raise StateMismatchError(path, f"a parameter of shape {list(fresh.shape)} ({fresh.dtype}) in the rebuilt "
                                       f"object, {list(saved.shape)} ({saved.dtype}) in the checkpoint")
    return saved


def _decode(fresh, saved: dict, tag, path, dec, loaded):
    from tensordict import TensorDictBase

    if tag == "__generator__":
        if not isinstance(fresh, torch.Generator):
            raise StateMismatchError(path, f"a torch.Generator in the checkpoint, {type(fresh).__name__} here")
        st = saved["__generator__"].cpu()        # a generator's state is a CPU byte tensor on every device
        if st.numel() == fresh.get_state().numel():
            fresh.set_state(st)
        else:   # another device type's generator (a run resumed on another device): a stream seeded from it
            from .device import seed_from_state

            fresh.manual_seed(seed_from_state(st))
        return fresh
    if tag == "__np_generator__":
        if not isinstance(fresh, np.random.Generator):
            raise StateMismatchError(path, f"a numpy Generator in the checkpoint, {type(fresh).__name__} here")
        fresh.bit_generator.state = saved["__np_generator__"]
        return fresh
    if tag == "__ndarray__":
        arr = saved["__ndarray__"].numpy().copy()
        if isinstance(fresh, np.ndarray) and fresh.shape == arr.shape and fresh.dtype == arr.dtype \
                and fresh.flags.writeable:
            fresh[...] = arr
            return fresh
        return arr
    if tag == "__npscalar__":
        return saved["__npscalar__"].numpy()[()]
    if tag == "__state_dict__":
        if not callable(getattr(fresh, "load_state_dict", None)):
            raise StateMismatchError(path, f"an optimizer in the checkpoint, {type(fresh).__name__} here")
        fresh.load_state_dict(dec(None, saved["__state_dict__"], path + ".state_dict()"))
        return fresh
    if tag == "__td__":
        td = _td_from_flat(saved["__td__"], saved["batch_size"])
        if isinstance(fresh, TensorDictBase) and fresh.batch_size == td.batch_size and \
                set(fresh.keys(True, True)) == set(td.keys(True, True)) and \
                all(fresh.get(k).shape == td.get(k).shape and fresh.get(k).dtype == td.get(k).dtype
                    for k in td.keys(True, True)):
            with torch.no_grad():
                fresh.update_(td)
            return fresh
        return td
    if tag == "__dict__":
        target = fresh if isinstance(fresh, dict) else {}
        for k, v in saved["__dict__"]:
            k = tuple(k) if isinstance(k, list) else k
            new = dec(target.get(k), v, f"{path}[{k!r}]")
            if k not in target or new is not target[k]:
                target[k] = new
        return target
    if tag in ("__list__", "__tuple__"):
        items = saved[tag]
        same = isinstance(fresh, (list, tuple)) and len(fresh) == len(items)
        out = [dec(fresh[i] if same else None, v, f"{path}[{i}]") for i, v in enumerate(items)]
        if tag == "__tuple__":
            return tuple(out)
        if isinstance(fresh, list) and same:
            fresh[:] = out
            return fresh
        return out
    if tag == "__set__":
        return set(saved["__set__"])
    if tag == "__object__":
        if fresh is None or _cls(fresh) != saved["__object__"]:
            have = "nothing" if fresh is None else f"a {_cls(fresh)}"
            raise StateMismatchError(path, f"a {saved['__object__']} in the checkpoint, {have} in the object built "
                                           f"from the config")
        attrs, copied = _attrs_and_source(fresh)
        attrs = attrs or {}
        setstate = getattr(type(fresh), "__setstate__", None)
        if setstate is not None and setstate is not torch.nn.Module.__setstate__:
            # the class's own pickling protocol: its __getstate__ gave the saved dict, its
            # __setstate__ takes the loaded one (e.g. TorchRL's storages rebuild shared counters)
            new = {k: dec(attrs.get(k), v, f"{path}.{k}") for k, v in saved["attrs"].items()
                   if not _made_while_running(attrs, k, v)}
            fresh.__setstate__({**attrs, **new})
            return fresh
        for k, v in saved["attrs"].items():
            if _made_while_running(attrs, k, v):
                continue
            cur = attrs.get(k)
            new = dec(cur, v, f"{path}.{k}")
            if copied or k not in attrs or new is not cur:   # a __getstate__ copy: written into, not the object
                if isinstance(fresh, torch.nn.Module) and k in ("_parameters", "_buffers", "_modules"):
                    raise StateMismatchError(f"{path}.{k}", "cannot be replaced")
                try:
                    object.__setattr__(fresh, k, new) if not isinstance(fresh, torch.nn.Module) else \
                        _module_setattr(fresh, k, new)
                except (AttributeError, TypeError) as err:
                    raise StateMismatchError(f"{path}.{k}", f"cannot be set ({err})") from None
        return fresh
    raise StateMismatchError(path, f"unknown entry {tag!r} in the checkpoint")


def _made_while_running(attrs: dict, k: str, saved) -> bool:
    """An object the rebuilt one does not hold (a transform's parent env, a cache): made again on use."""
    return attrs.get(k) is None and isinstance(saved, dict) and ("__object__" in saved or "__ref__" in saved)


def _module_setattr(module: torch.nn.Module, name: str, value) -> None:
    if name in module._buffers:
        module._buffers[name] = value
    elif name in module.__dict__ or not isinstance(value, (torch.nn.Module, torch.nn.Parameter)):
        module.__dict__[name] = value
    else:
        setattr(module, name, value)


def _td_from_flat(flat: dict, batch_size):
    from tensordict import TensorDict

    td = TensorDict(batch_size=batch_size)
    for k, v in flat.items():
        td.set(k, v)
    return td
