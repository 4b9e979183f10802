"""Common machinery of the batched thesis environments.

Every environment of ``envs/`` is a torch-native :class:`torchrl.envs.EnvBase` with a leading batch
shape ``[R, E]`` (any leading shape works: ``[E]``, ``[R, E]``, ``[1]``), shaped like TorchRL's
``envs/custom/pendulum.py``: ``_make_spec``, ``_reset``, ``_step``, ``_set_seed`` with an owned
``torch.Generator``, and the physics constants in one frozen dataclass (``params``).

The environments are *stateless* in the TorchRL sense: the whole simulator state is the
``"observation"`` entry of the tensordict plus the integer control-step counter ``"t"`` (steps since
the last reset, used for the horizon).  ``_step`` reads both from its input and writes the next ones,
so any tensordict that carries a valid state can be stepped (handy for tests and offline IRL).

Termination follows TorchRL: ``terminated`` marks absorbing states (gate, fall, catch, leaving the
field), ``truncated`` marks the horizon, ``done = terminated | truncated``.
"""
from __future__ import annotations

import math
from typing import Sequence

import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Bounded, Categorical, Composite, Unbounded
from torchrl.envs import EnvBase

__all__ = ["BatchedEnv", "as_batch_size", "wrap_angle"]


def as_batch_size(batch_size) -> torch.Size:
    """Validate a batch shape given as an int or a sequence of ints.

    Raises ``ValueError`` naming ``batch_size`` when an entry is not a positive integer.
    """
    if isinstance(batch_size, int):
        batch_size = (batch_size,)
    try:
        dims = tuple(batch_size)
    except TypeError:
        raise ValueError(
            f"batch_size must be an int or a sequence of positive ints such as [R, E], got {batch_size!r}"
        ) from None
    if len(dims) == 0:
        raise ValueError("batch_size must have at least one dimension, e.g. [1] or [R, E]; got []")
    for d in dims:
        if isinstance(d, bool) or not isinstance(d, int) or d <= 0:
            raise ValueError(
                f"batch_size must contain only positive ints (e.g. [R, E] = [4, 64]); got {list(dims)!r}"
            )
    return torch.Size(dims)


def wrap_angle(a: torch.Tensor) -> torch.Tensor:
    """Wrap angles to [-pi, pi)."""
    return torch.remainder(a + math.pi, 2 * math.pi) - math.pi


class BatchedEnv(EnvBase):
    """Base of the thesis environments.

    Subclasses define ``state_dim``, ``action_dim``, ``horizon``, ``gamma`` and implement
    ``_initial_state(shape)`` (fresh start states for the whole batch), ``_dynamics(state, action)``
    returning ``(next_state, reward, terminated)`` with ``reward``/``terminated`` of shape
    ``[*B, 1]``, and optionally override ``_observation_spec_entry`` and ``_action_bounds``.

    Args:
        batch_size: leading batch shape, e.g. ``[R, E]``; every entry a positive int.
        dtype: floating dtype of states, actions and rewards (``torch.float32`` or ``torch.float64``).
        device: torch device.
        seed: seed of the environment's own ``torch.Generator`` (``None`` draws one from torch).
        check_finite: refuse a NaN or infinite action with a ``ValueError`` naming the env, the batch
            index and the step ``t`` (default ``True``).  The dynamics would turn it into a NaN state
            while the reward stays finite, so a diverged agent would look merely bad.  The check
            costs one reduction and one host sync per step; turn it off (``check_finite=False``)
            where that sync costs too much, e.g. on an accelerator.
    """

    state_dim: int
    action_dim: int
    horizon: int
    gamma: float
    default_dtype: torch.dtype = torch.float32
    #: ``_step`` writes the reward and every done flag in their spec shapes and ``_reset`` fills every
    #: row from ``"_reset"`` alone, so the control graph's env (``hcgl_torchrl.graph.env.GraphEnv``)
    #: may step it on its lean path
    lean_step: bool = True

    def __init__(self, batch_size: Sequence[int] | int = (1,), *, dtype: torch.dtype | None = None,
                 device: str | torch.device = "cpu", seed: int | None = None, check_finite: bool = True):
        batch_size = as_batch_size(batch_size)
        if not isinstance(check_finite, bool):
            raise ValueError(f"check_finite must be True or False, got {check_finite!r}")
        self.check_finite = check_finite
        dtype = self.default_dtype if dtype is None else dtype
        if dtype not in (torch.float32, torch.float64):
            raise ValueError(f"dtype must be torch.float32 or torch.float64, got {dtype!r}")
        super().__init__(device=device, batch_size=batch_size)
        self.dtype_ = dtype
        self.rng = torch.Generator(device=self.device)
        self._make_spec()
        self._act_shape = tuple(self.action_spec.shape)
        if seed is None:
            seed = int(torch.empty((), dtype=torch.int64).random_().item())
        self.set_seed(seed)

    # ------------------------------------------------------------------ specs
    def _action_bounds(self) -> tuple[torch.Tensor, torch.Tensor] | None:
        """Action box ``(low, high)`` of shape ``[action_dim]``; ``None`` for an unbounded action."""
        return None

    def _observation_bounds(self) -> tuple[torch.Tensor, torch.Tensor] | None:
        """State box if the dynamics keep the state inside it; ``None`` otherwise (``Unbounded``)."""
        return None

    def _make_spec(self) -> None:
        B, dt = self.batch_size, self.dtype_
        ob = self._observation_bounds()
        if ob is None:
            obs = Unbounded(shape=(*B, self.state_dim), dtype=dt, device=self.device)
        else:
            obs = Bounded(low=ob[0].to(dt).expand(*B, self.state_dim),
                          high=ob[1].to(dt).expand(*B, self.state_dim),
                          shape=(*B, self.state_dim), dtype=dt, device=self.device)
        self.observation_spec = Composite(
            observation=obs,
            t=Bounded(low=0, high=self.horizon, shape=(*B, 1), dtype=torch.int64, device=self.device),
            shape=B, device=self.device,
        )
        ab = self._action_bounds()
        if ab is None:
            self.action_spec = Unbounded(shape=(*B, self.action_dim), dtype=dt, device=self.device)
        else:
            self.action_spec = Bounded(low=ab[0].to(dt).expand(*B, self.action_dim),
                                       high=ab[1].to(dt).expand(*B, self.action_dim),
                                       shape=(*B, self.action_dim), dtype=dt, device=self.device)
        self.reward_spec = Unbounded(shape=(*B, 1), dtype=dt, device=self.device)
        flag = lambda: Categorical(2, shape=(*B, 1), dtype=torch.bool, device=self.device)  # noqa: E731
        self.done_spec = Composite(done=flag(), terminated=flag(), truncated=flag(), shape=B,
                                   device=self.device)

    # ------------------------------------------------------------------ seeding
    def _set_seed(self, seed: int | None) -> None:
        self.rng.manual_seed(int(seed) % (2**63))

    # ------------------------------------------------------------------ helpers for subclasses
    def _randn(self, *shape: int) -> torch.Tensor:
        return torch.randn(shape, generator=self.rng, dtype=self.dtype_, device=self.device)

    def _rand(self, *shape: int) -> torch.Tensor:
        return torch.rand(shape, generator=self.rng, dtype=self.dtype_, device=self.device)

    def _initial_state(self, shape: torch.Size) -> torch.Tensor:  # pragma: no cover - abstract
        raise NotImplementedError

    def _dynamics(self, state: torch.Tensor, action: torch.Tensor):  # pragma: no cover - abstract
        raise NotImplementedError

    def _check_action(self, action: torch.Tensor) -> None:
        if tuple(action.shape) != self._act_shape or action.dtype != self.dtype_:
            raise ValueError(
                f"{type(self).__name__}: action must have shape {list(self._act_shape)} (batch_size + "
                f"[{self.action_dim}]) and dtype {self.dtype_}; got shape {list(action.shape)} and dtype "
                f"{action.dtype}. Build it with env.action_spec.rand() or cast with .to(env.dtype_)."
            )

    def _check_finite_action(self, action: torch.Tensor, t: torch.Tensor) -> None:
        """Raise on the first NaN or infinite action entry.

        Fast path: one sum and one host sync per step (a NaN or inf entry makes the sum NaN or inf; a
        sum that overflows on finite entries falls through to the exact test and passes), cheaper than
        ``torch.isfinite(action).all()``, which allocates a mask first (the check's cost per step:
        ``python -m bench.envs``, ``check_us_*``)."""
        if math.isfinite(action.sum().item()):
            return
        bad = ~torch.isfinite(action).all(-1)
        if not bool(bad.any()):
            return
        idx = [int(i) for i in bad.nonzero()[0]]
        where = f"(run {idx[0]}, env {idx[1]})" if len(idx) == 2 else f"{idx}"
        raise ValueError(
            f"{type(self).__name__}: non-finite action {action[tuple(idx)].tolist()} at batch index {where}, "
            f"step t={int(t[tuple(idx)].reshape(-1)[0])} ({int(bad.sum())} of {bad.numel()} envs); the agent "
            f"diverged: check its learning rate / outputs for NaN (or build the env with check_finite=False "
            f"to step it anyway)")

    def _check_state(self, state: torch.Tensor) -> None:
        if state.dtype != self.dtype_ or state.shape[-1] != self.state_dim:
            raise ValueError(
                f"{type(self).__name__}: observation must have trailing size {self.state_dim} and dtype "
                f"{self.dtype_}; got shape {list(state.shape)} and dtype {state.dtype}. States come from "
                f"env.reset(); build the env with dtype={state.dtype} to step {state.dtype} states.")

    # ------------------------------------------------------------------ EnvBase API
    def _reset(self, tensordict: TensorDictBase | None, **kwargs) -> TensorDictBase:
        B = self.batch_size
        state = self._initial_state(B)
        t = torch.zeros((*B, 1), dtype=torch.int64, device=self.device)
        if tensordict is not None and "_reset" in tensordict.keys() and "observation" in tensordict.keys():
            # Partial reset: keep the rows that are not reset (TorchRL merges too; doing it here keeps
            # _reset's output valid on its own).
            mask = tensordict.get("_reset").reshape(*B, 1)
            state = torch.where(mask, state, tensordict.get("observation"))
            if "t" in tensordict.keys():
                t = torch.where(mask, t, tensordict.get("t"))
        false = torch.zeros((*B, 1), dtype=torch.bool, device=self.device)
        return TensorDict(
            {"observation": state, "t": t, "done": false, "terminated": false.clone(),
             "truncated": false.clone()},
            batch_size=B, device=self.device,
        )

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        action = tensordict.get("action")
        self._check_action(action)
        state = tensordict.get("observation")
        self._check_state(state)
        t = tensordict.get("t")
        if self.check_finite:
            self._check_finite_action(action, t)
        next_state, reward, terminated = self._dynamics(state, action)
        t = t + 1
        truncated = (t >= self.horizon) & ~terminated
        return TensorDict(
            {"observation": next_state, "t": t, "reward": reward, "done": terminated | truncated,
             "terminated": terminated, "truncated": truncated},
            batch_size=self.batch_size, device=self.device,
        )
