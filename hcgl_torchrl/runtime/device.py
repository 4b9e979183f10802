"""The run's ``device`` (docs/device.md): its check, and moving a built agent onto it.

:func:`resolve_device` turns the config key ``device`` (``cpu``, ``cuda``, ``cuda:N``, ``mps``) into a
``torch.device``; a form it does not know, or an accelerator this machine lacks, is a one-line
:class:`~hcgl_torchrl.config.ConfigError` naming the key and the fix.  ``hcgl_torchrl.config.validate``
calls it, so a run that asks for CUDA on a machine without CUDA stops before anything is built.

:func:`move_to_device` puts everything an agent holds on a device: the parameters and buffers of
every ``nn.Module`` (in place: a parameter keeps its identity, so an optimizer still holds it), the
tensors and TensorDicts held as plain attributes, optimizer state, the storage device of replay
buffers, and the project's own generators.  A ``torch.Generator`` cannot change device: a new one is
made on the device and seeded with the old one's seed (a fresh stream there; on the device it already
is on, a generator is kept as it is, so moving to the same device changes nothing).  What TorchRL's
replay-buffer machinery holds (the sampler's generator, the writer's counters) stays on the CPU,
where TorchRL draws the sample indices; the rows they pick are gathered on the storage's device.
An object with a ``_move_to_device(device)`` method moves itself (e.g. the loss learners' stream of
the global RNG, :class:`~hcgl_torchrl.learners.torchrl_loss.policy.OwnedRNG`).
"""
from __future__ import annotations

import re

import torch
from torch import nn

from ..config.fields import ConfigError

__all__ = ["DEVICE_FORMS", "resolve_device", "move_to_device", "seed_from_state"]

#: The forms the ``device`` key takes.
DEVICE_FORMS = ("cpu", "cuda", "cuda:N", "mps")
_FORM = re.compile(r"^(cpu|mps|cuda(:\d+)?)$")


def resolve_device(value, key: str = "device") -> torch.device:
    """``value`` (a string of :data:`DEVICE_FORMS` or a ``torch.device``) as a ``torch.device`` this
    machine has; :class:`ConfigError` (one line naming ``key``) otherwise.  ``cuda`` is ``cuda:0``'s
    current device as torch reads it; the check creates nothing on the device."""
    if isinstance(value, torch.device):
        value = str(value)
    if not isinstance(value, str) or not _FORM.match(value):
        raise ConfigError(key, f"config key `{key}` = {value!r} is not allowed: expected one of "
                               f"{', '.join(DEVICE_FORMS)} (N a CUDA device index, e.g. cuda:1)")
    dev = torch.device(value)
    if dev.type == "cuda":
        if not torch.cuda.is_available():
            why = ("this torch is built without CUDA" if torch.version.cuda is None
                   else "torch sees no CUDA device here")
            raise ConfigError(key, f"config key `{key}` = {value!r} is not available: {why} (torch "
                                   f"{torch.__version__}); run with {key}=cpu, or on a machine with a GPU and a "
                                   f"CUDA build of torch")
        n = torch.cuda.device_count()
        if dev.index is not None and dev.index >= n:
            raise ConfigError(key, f"config key `{key}` = {value!r} is not available: this machine has {n} CUDA "
                                   f"device(s), cuda:0..cuda:{n - 1}; pick one of them")
    if dev.type == "mps" and not torch.backends.mps.is_available():
        raise ConfigError(key, f"config key `{key}` = {value!r} is not available: torch sees no MPS device here "
                               f"(Apple silicon with an MPS build of torch); run with {key}=cpu")
    return dev


def seed_from_state(state: torch.Tensor) -> int:
    """A seed derived from a generator state (a byte tensor): how a saved stream of another device type
    continues here (a CPU Mersenne-Twister state cannot be loaded into a CUDA Philox generator, nor
    the other way round), the same seed for the same state."""
    import hashlib

    return int.from_bytes(hashlib.sha256(state.cpu().numpy().tobytes()).digest()[:8], "little") >> 1


def _same(a: torch.device, b: torch.device) -> bool:
    """``cuda`` and ``cuda:<current>`` are the same device."""
    if a.type != b.type:
        return False
    if a.index == b.index or a.type == "cpu":
        return True
    cur = torch.cuda.current_device() if a.type == "cuda" and torch.cuda.is_available() else 0
    return (a.index if a.index is not None else cur) == (b.index if b.index is not None else cur)


def _move_tensor(t: torch.Tensor, device: torch.device) -> torch.Tensor:
    """``t`` on ``device``, the same tensor object where torch allows it (``t.data = ...`` between CPU
    and CUDA, as ``nn.Module.to`` does; else ``torch.utils.swap_tensors``), so that every holder of a
    shared tensor (a block and its learner, an optimizer) sees it moved; a new tensor otherwise."""
    new = t.detach().to(device)
    try:
        with torch.no_grad():
            t.data = new
        return t
    except RuntimeError:                # a device whose tensors torch cannot assign in place (meta)
        pass
    new = nn.Parameter(new, t.requires_grad) if isinstance(t, nn.Parameter) else new
    try:
        torch.utils.swap_tensors(t, new)
        return t
    except RuntimeError:
        return new


def _generator_on(device: torch.device, seed: int) -> torch.Generator:
    """A generator on ``device`` seeded with ``seed`` (the one a moved generator is replaced by)."""
    return torch.Generator(device=device).manual_seed(seed)


def _torchrl_rb_types() -> tuple:
    from torchrl.data import ReplayBuffer
    from torchrl.data.replay_buffers import Sampler, Storage, Writer

    return ReplayBuffer, Storage, Sampler, Writer


def move_to_device(obj, device):
    """Put ``obj`` (an agent, a block, a learner: any object) and everything it holds on ``device``
    (module docstring); returns ``obj`` (or its replacement where it is itself a tensor, a
    TensorDict or a generator).  Shared objects stay shared."""
    from tensordict import TensorDictBase
    from torchrl.data import TensorSpec

    from .state import _skipped

    device = torch.device(device)
    rb, storage_t, sampler_t, writer_t = _torchrl_rb_types()
    spec_t = TensorSpec
    done: dict[int, object] = {}
    alive: list = []

    def move(o, keep_generators=False):
        if o is None or type(o) in (bool, int, float, str, bytes):
            return o
        if isinstance(o, spec_t):
            return o if o.device is not None and _same(o.device, device) else o.to(device)
        if _skipped(o) or (keep_generators and isinstance(o, torch.Generator)):
            return o
        if id(o) in done:
            return done[id(o)]
        done[id(o)] = o
        alive.append(o)
        new = _move_new(o)
        done[id(o)] = new
        return new

    def _move_new(o):
        if isinstance(o, torch.Tensor):
            return o if _same(o.device, device) else _move_tensor(o, device)
        if isinstance(o, torch.Generator):
            return o if _same(o.device, device) else _generator_on(device, o.initial_seed())
        if isinstance(o, TensorDictBase) and not isinstance(o, nn.Module):
            return o if o.device is not None and _same(o.device, device) else o.to(device)
        hook = getattr(o, "_move_to_device", None)
        if callable(hook) and not isinstance(o, type):   # an object that knows how it moves (an RNG stream)
            hook(device)
            return o
        if isinstance(o, torch.optim.Optimizer):
            o.load_state_dict(o.state_dict())   # casts the state to its parameters' (moved) device
            return o
        if isinstance(o, (sampler_t, writer_t)):
            return o                          # index machinery: on the CPU, where TorchRL draws
        if isinstance(o, storage_t):
            if hasattr(o, "device") and o.device != "auto":
                o.device = device
            _walk_attrs(o, keep_generators=True)
            return o
        if isinstance(o, dict):
            for k in list(o):
                v = move(o[k])
                if v is not o[k]:
                    o[k] = v
            return o
        if isinstance(o, list):
            o[:] = [move(v) for v in o]
            return o
        if isinstance(o, tuple):
            new = tuple(move(v) for v in o)
            return o if all(a is b for a, b in zip(new, o)) else (type(o)(*new) if hasattr(o, "_fields") else new)
        if isinstance(o, nn.Module):          # parameters and buffers, in place where torch can
            for name, t in [*o.named_parameters(recurse=False), *o.named_buffers(recurse=False)]:
                if t is not None:
                    new = move(t)
                    if new is not t:
                        setattr(o, name, new)
        _walk_attrs(o, keep_generators=isinstance(o, rb))   # a replay buffer's generator: TorchRL draws on the CPU
        return o

    def _walk_attrs(o, keep_generators=False):
        attrs = getattr(o, "__dict__", None)
        if not isinstance(attrs, dict):
            return
        skip = ("_parameters", "_buffers", "_modules", "_cache") if isinstance(o, nn.Module) else ("_cache",)
        for k, v in list(attrs.items()):
            if k in skip:
                continue
            new = move(v, keep_generators)
            if new is not v:
                attrs[k] = new
        if isinstance(o, nn.Module):
            for m in o.children():
                move(m)

    return move(obj)
