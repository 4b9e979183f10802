"""The env contract of ``hcgl_torchrl.train`` (docs/train.md, "Your own experiment"): how a config's
``env`` / ``agent`` factories are called, what they must return, J's discount and the observation
key, each breach a one-line error naming the factory or key and the fix."""
from __future__ import annotations

import importlib
import inspect

import torch
from hydra.errors import InstantiationException
from hydra.utils import instantiate
from omegaconf import DictConfig, OmegaConf

__all__ = ["observation_key", "env_gamma", "make_env"]


def observation_key(value):
    """The config's ``observation_key`` as tensordict key(s): ``"observation"`` stays a string, a
    dotted ``"agent.pos"`` is the nested key ``("agent", "pos")``, and a list is several keys (each
    written the same way), e.g. ``[pixels, agent.pos]``."""
    one = lambda k: tuple(k.split(".")) if "." in k else k  # noqa: E731
    if isinstance(value, str):
        return one(value)
    return [one(k) for k in value]


def _wrappers() -> tuple:
    """Env classes that wrap one ``base_env``."""
    from torchrl.envs import TransformedEnv

    try:
        from hcgl_torchrl.graph.runs import RunsEnv
    except ImportError:
        return (TransformedEnv,)
    return TransformedEnv, RunsEnv


def env_gamma(env) -> float | None:
    """The env's ``gamma`` attribute, or None when it has none.

    Looked up without ``getattr``'s fallbacks: TorchRL's batched envs forward unknown attributes to
    their workers and recurse without end on a missing one. A wrapper (``TransformedEnv``, the
    graph's ``RunsEnv``) is searched down its ``base_env`` unless it has a ``gamma`` value of its own."""
    wrappers = _wrappers()
    while env is not None:
        g = inspect.getattr_static(env, "gamma", None)
        if g is not None and not isinstance(g, property):
            return float(env.gamma)
        if isinstance(env, wrappers):
            env = env.base_env
        else:
            return None if g is None else float(env.gamma)   # the env's own property
    return None


def _locate(target: str):
    """The object ``a.b.name`` names, imported as Hydra's ``_target_`` is, but raising the bare
    import error (the module, or the attribute, that is missing)."""
    parts = target.split(".")
    for i in range(len(parts) - 1, 0, -1):
        mod = ".".join(parts[:i])
        try:
            obj = importlib.import_module(mod)
        except ModuleNotFoundError as e:
            if e.name and (mod == e.name or mod.startswith(e.name + ".")):
                continue                    # not a module: a shorter prefix may be
            raise                           # the module exists; an import inside it failed
        for a in parts[i:]:
            obj = getattr(obj, a)
        return obj
    raise ModuleNotFoundError(f"No module named {parts[0]!r}")


def _factory(cfg: DictConfig, group: str, passed: dict):
    """Import ``cfg.<group>._target_`` and check that it accepts the keyword arguments train passes
    and the group's own keys; returns the target's name and the call as text (for errors)."""
    target = OmegaConf.select(cfg, f"{group}._target_")
    if not isinstance(target, str):
        raise ValueError(f"config group `{group}` has no `_target_`: set `{group}: {{_target_: "
                         f"mymodule.make_{group}}}` in your exp file or pick one with `{group}=<name>`")
    try:
        fn = _locate(target)
    except ModuleNotFoundError as e:
        raise ValueError(f"`{group}._target_` = {target!r} cannot be imported ({e}); run from the folder that holds "
                         f"its module (python -m puts it on sys.path) or add that folder to PYTHONPATH") from None
    except AttributeError as e:
        raise ValueError(f"`{group}._target_` = {target!r} cannot be imported ({e}): check the name") from None
    own = [k for k in cfg[group] if not str(k).startswith("_")]
    call = ", ".join([f"{k}={v}" for k, v in passed.items()] + [f"{k}=..." for k in own])
    try:
        params = inspect.signature(fn).parameters
    except (TypeError, ValueError):     # builtins without a signature: the call itself will tell
        return target, call
    if not any(p.kind is p.VAR_KEYWORD for p in params.values()):
        missing = [k for k in [*passed, *own] if k not in params or params[k].kind is params[k].POSITIONAL_ONLY]
        if missing:
            raise ValueError(f"{group} factory `{target}` does not accept {', '.join(map(repr, missing))}: train calls "
                             f"it as {target}({call}); add the parameters (or **kwargs), or drop the key (keys of the "
                             f"default `{group}` are dropped by `- override /{group}: null` in the exp file's defaults)")
    return target, call


def _accepts(target, name: str) -> bool:
    """Whether the factory ``target`` names has a parameter ``name`` (``**kwargs`` does not count: it
    may pass the keyword on to something that does not take it)."""
    try:
        params = inspect.signature(_locate(target)).parameters
    except (TypeError, ValueError, ImportError, AttributeError):
        return False
    return name in params and params[name].kind is not params[name].POSITIONAL_ONLY


def _instantiate(cfg, group, target, call, **kwargs):
    try:
        return instantiate(cfg[group], **kwargs)
    except InstantiationException as e:
        if isinstance(e.__cause__, TypeError):
            raise ValueError(f"{group} factory `{target}` raised TypeError when called as {target}({call}): "
                             f"{e.__cause__}") from e.__cause__
        raise


def make_env(cfg: DictConfig):
    """Build ``cfg.env`` under the env contract (module docstring) and check what it returned."""
    from torchrl.envs import EnvBase

    R, E = cfg.runs, cfg.envs_per_run
    dtype = {None: None, "float32": torch.float32, "float64": torch.float64}[cfg.dtype]
    kwargs = {"batch_size": [R, E], "seed": cfg.seed, **({"dtype": dtype} if dtype is not None else {})}
    device = cfg.get("device", "cpu")
    from .device import resolve_device

    resolve_device(device)                  # a CUDA request without CUDA: one line, before the env is built
    if device != "cpu" or _accepts(OmegaConf.select(cfg, "env._target_"), "device"):
        kwargs["device"] = device           # docs/device.md; a factory without `device` is refused off the CPU
    target, call = _factory(cfg, "env", kwargs)
    env = _instantiate(cfg, "env", target, call, **kwargs)
    if not isinstance(env, EnvBase):
        raise ValueError(f"env factory `{target}` returned a {type(env).__name__}, not a TorchRL EnvBase: wrap a "
                         f"gymnasium env as torchrl.envs.GymWrapper(env) (or build it with torchrl.envs.GymEnv)")
    if env.device is not None and torch.device(env.device).type != torch.device(device).type:
        raise ValueError(f"env factory `{target}` returned an env on {env.device}, but the config key `device` is "
                         f"{device!r}: build the env on the `device` train passes")
    bs = list(env.batch_size)
    if bs not in ([R, E], [R * E]) and not (bs == [] and R * E == 1):
        raise ValueError(f"env factory `{target}` returned batch size {bs}; train needs [runs, envs_per_run] = "
                         f"[{R}, {E}] or [runs * envs_per_run] = [{R * E}]{' or []' if R * E == 1 else ''}: build it "
                         f"with the `batch_size` train passes, or set runs= / envs_per_run= to match it")
    try:                                # the graph's mapping of runs onto an env (docs/graph.md)
        from hcgl_torchrl.graph.runs import as_runs_env
    except ModuleNotFoundError as e:
        if e.name != "hcgl_torchrl.graph.runs":
            raise
        as_runs_env = None
    if as_runs_env is not None:
        env = as_runs_env(env, R)
    elif bs != [R, E]:
        raise ValueError(f"env factory `{target}` returned batch size {bs}; this version needs exactly [runs, "
                         f"envs_per_run] = [{R}, {E}]: build it with the `batch_size` train passes")
    return env


def _gamma(cfg, env) -> float:
    g = cfg.get("gamma")
    g = env_gamma(env) if g is None else float(g)
    if g is None:
        names, e = [type(env).__name__], env
        while isinstance(e, _wrappers()):
            e = e.base_env
            names.append(type(e).__name__)
        raise ValueError(f"J needs a discount and the env ({' over '.join(names)}) has no `gamma` attribute: set "
                         f"gamma=<discount> in the config or give the env a `gamma` attribute")
    return g


def _check_observation_keys(env, keys) -> None:
    have = list(env.observation_spec.keys(True, True))
    for k in keys if isinstance(keys, list) else [keys]:
        if k not in have:
            raise ValueError(f"config key `observation_key` = {k!r} is not an observation of the env; it has "
                             f"{have} (nested keys are written `a.b`)")
