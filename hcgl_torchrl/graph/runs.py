"""Runs onto any TorchRL environment: the one rule that maps an env's batch shape to ``[R, E]``.

Every tensor of the control graph carries a leading ``[R runs, E environments]`` batch shape
(docs/graph.md, "Keys").  The environments of ``envs/`` are built that way; an environment the project did not
write comes in with its own shape and :func:`as_runs_env` maps it by one rule:

* ``[R, E]`` is used as it is (``runs``, if given, must equal ``R``): the env is returned unchanged,
  no wrapper, no overhead;
* ``[E]`` (TorchRL ``GymEnv(..., num_envs=E)``, ``GymWrapper`` over a gymnasium vector env,
  ``SerialEnv`` / ``ParallelEnv``) becomes ``[1, E]``, or with ``runs=R`` becomes ``[R, E // R]``:
  run ``r`` owns the sub-environments ``r * E/R .. (r + 1) * E/R - 1`` (row-major reshape);
* unbatched ``[]`` (``GymEnv("Pendulum-v1")``) becomes ``[1, 1]`` (``runs`` must be 1 or ``None``);
* anything else (3+ dims, ``E`` not divisible by ``runs``, ``runs < 1``) is refused with a
  one-line ``ValueError`` that gives the fix.

The mapping is :class:`RunsEnv`, an ``EnvBase`` around the inner env that reshapes specs,
actions, (partial) reset masks and outputs between the two shapes; it calls only the inner env's
public ``reset`` / ``step`` / ``set_seed``, as TorchRL's ``SerialEnv`` does with its workers.
TorchRL's ``BatchSizeTransform(reshape_fn=...)`` was the first choice, but it hands the inner env
the outer ``_reset`` mask (``[R, E, 1]`` for an ``[E]`` env) and, with the inverse applied on reset,
gives every later transform (``TensorDictPrimer``) a reset input of the inner shape, so partial
resets break; hence the small env here.
"""
from __future__ import annotations

import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.envs import EnvBase

__all__ = ["as_runs_env", "runs_batch_size", "RunsEnv", "RULE"]

RULE = ("the env batch shape must be [R, E] (used as is), [E] (-> [1, E], or [R, E // R] with runs=R) "
        "or [] (-> [1, 1])")


def _check_runs(runs):
    if runs is not None and (isinstance(runs, bool) or not isinstance(runs, int) or runs < 1):
        raise ValueError(f"as_runs_env: runs must be a positive int or None, got {runs!r}; {RULE}")


def runs_batch_size(batch_size, runs: int | None = None) -> torch.Size:
    """The ``[R, E]`` batch shape :func:`as_runs_env` gives an env of ``batch_size`` (the rule of
    the module docstring); raises the rule's ``ValueError`` for a shape it refuses."""
    _check_runs(runs)
    bs = torch.Size(batch_size)
    if len(bs) == 2:
        if runs is not None and runs != bs[0]:
            raise ValueError(f"as_runs_env: the env batch shape is [R, E] = {list(bs)}, but runs={runs}; "
                             f"build the env with batch_size=[{runs}, E] or pass runs={bs[0]} (or None)")
        return bs
    if len(bs) == 1:
        R = 1 if runs is None else runs
        if bs[0] % R:
            raise ValueError(f"as_runs_env: an [E] env is split into runs=R equal groups of E // R, but E = "
                             f"{bs[0]} is not divisible by runs={R}; build the env with num_envs = runs * envs_per_run "
                             f"(e.g. {R * max(1, bs[0] // R)})")
        return torch.Size([R, bs[0] // R])
    if len(bs) == 0:
        if runs not in (None, 1):
            raise ValueError(f"as_runs_env: an unbatched env gives one run, but runs={runs}; batch it with "
                             f"SerialEnv({runs}, make_env) (or GymEnv(..., num_envs={runs})) and pass runs={runs}")
        return torch.Size([1, 1])
    raise ValueError(f"as_runs_env: cannot map the env batch shape {list(bs)} onto [R, E]: {RULE}; "
                     f"flatten it (e.g. SerialEnv over the sub-envs, or TorchRL's BatchSizeTransform"
                     f"(reshape_fn=lambda td: td.reshape(R, E)))")


def as_runs_env(env: EnvBase, runs: int | None = None) -> EnvBase:
    """``env`` with batch shape ``[R, E]`` by the rule of the module docstring.

    An env already ``[R, E]`` is returned unchanged; otherwise a :class:`RunsEnv` around it.
    """
    if not isinstance(env, EnvBase):
        raise TypeError(f"as_runs_env: expected a TorchRL EnvBase, got {type(env).__name__}; wrap a gymnasium "
                        f"env with torchrl.envs.GymWrapper(env) or use GymEnv(name)")
    bs = runs_batch_size(env.batch_size, runs)
    if bs == env.batch_size:
        return env
    return RunsEnv(env, bs)


class RunsEnv(EnvBase):
    """An env of batch ``[]`` or ``[E]`` seen as ``[R, E']`` (``R * E' = max(E, 1)``); built by
    :func:`as_runs_env`.  ``base_env`` is the inner env; ``set_seed``, ``close`` and ``gamma`` (when
    the inner env has one) pass through to it."""

    def __init__(self, env: EnvBase, batch_size):
        batch_size = torch.Size(batch_size)
        if batch_size.numel() != max(env.batch_size.numel(), 1) or len(batch_size) != 2:
            raise ValueError(f"RunsEnv: cannot view the batch shape {list(env.batch_size)} as {list(batch_size)}; "
                             f"use as_runs_env(env, runs)")
        super().__init__(device=env.device, batch_size=batch_size)
        self.base_env = env
        self.inner_batch_size = env.batch_size
        self._stepped = False
        # what a step may read: actions, declared state, observations (stateless envs read those back)
        self._step_keys = list(dict.fromkeys(k for spec in (env.full_action_spec, env.full_state_spec,
                                                            env.full_observation_spec) for k in spec.keys(True, True)))
        for name in ("full_observation_spec", "full_reward_spec", "full_done_spec", "full_action_spec",
                     "full_state_spec"):
            setattr(self, name, getattr(env, name).clone().reshape(batch_size))

    @property
    def gamma(self):
        try:
            return self.base_env.gamma
        except AttributeError:
            raise AttributeError(f"{type(self.base_env).__name__} has no attribute 'gamma'") from None

    def _to_inner(self, td: TensorDictBase) -> TensorDictBase:
        return td.reshape(self.inner_batch_size)

    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs) -> TensorDictBase:
        full = tensordict is None or not any(k in tensordict.keys(True) for k in self.reset_keys)
        if full and self._stepped:
            # a full reset after steps, said explicitly: TorchRL's VecGymEnvTransform (GymWrapper over a
            # gymnasium vector env) reads a reset without a mask as "reset the envs done at the last
            # step" and gives the other envs their last observation although gymnasium reset them all
            # (before the first step it refuses an explicit mask, hence the flag)
            mask = self._full_reset_mask()
            tensordict = mask if tensordict is None else tensordict.clone(False).update(mask)
        inner = None if tensordict is None or tensordict.is_empty() else self._to_inner(tensordict)
        return self.base_env.reset(inner, **kwargs).reshape(self.batch_size)

    def _full_reset_mask(self) -> TensorDictBase:
        mask = TensorDict({}, batch_size=self.batch_size, device=self.device)
        for key in self.reset_keys:
            node = key[:-1] if isinstance(key, tuple) else ()
            shape = self.full_done_spec[(*node, "done")].shape
            mask.set(key, torch.ones(shape, dtype=torch.bool, device=self.device))
        return mask

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        self._stepped = True
        out = self.base_env.step(self._to_inner(tensordict.select(*self._step_keys, strict=False)))
        return out.get("next").reshape(self.batch_size)

    def set_seed(self, seed: int | None = None, static_seed: bool = False) -> int | None:
        """Seeds the inner env (its own rule, e.g. ``SerialEnv`` seeds each worker) and returns its next seed."""
        return self.base_env.set_seed(seed, static_seed=static_seed)

    def _set_seed(self, seed: int | None) -> None:
        self.base_env.set_seed(seed)

    def close(self, *, raise_if_closed: bool = True):
        self.is_closed = True
        self.base_env.close(raise_if_closed=raise_if_closed)

    def __repr__(self) -> str:
        return (f"RunsEnv(batch_size={list(self.batch_size)}, base_env={type(self.base_env).__name__}"
                f"(batch_size={list(self.inner_batch_size)}))")
