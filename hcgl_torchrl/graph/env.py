"""The env the control graph runs on: a ``TransformedEnv`` with a lean ``step_and_maybe_reset``.

:meth:`CompiledGraph.wrap_env` returns a :class:`GraphEnv`: ``TransformedEnv(env,
GraphEnvTransform(...))`` whose ``step_and_maybe_reset`` -- the call a TorchRL ``Collector`` and
``env.rollout(..., break_when_any_done=False)`` make once per control cycle (thesis §4.1: one cycle =
one env step) -- does the same work as TorchRL's generic one in far fewer tensordict operations:

* the step: the base env's ``_step``, the policy's ``("next", ...)`` entries, then the fused
  transform's ``_step`` (``is_init``, the reward interface, the carried keys), with no per-step spec
  walk (``_step_proc_data``, ``_complete_done``);
* ``step_mdp``: the root entries (less ``"next"``, the done keys and the reward) overlaid with the
  ``"next"`` entries that are observations or done flags (the keys of TorchRL's ``step_mdp``);
* the partial reset: where any env is done, the base env's ``_reset`` (given only ``"_reset"``, as
  TorchRL's ``select_reset_only`` does) merged row-wise into the carried tensordict with one
  ``torch.where`` per entry it writes, and the transform's reset values (``is_init``, the reward
  interface, the carried defaults) merged as scalars, with no full tensors built for them.

The values are the generic path's, bit for bit, with one departure that no batch shows: in the rows
of a partial reset TorchRL also zeroes the entries the reset does not write (the outputs of the
blocks in the cycle just run); the lean path leaves them, since the next cycle writes each before
any block reads it.  Tests step both paths from one seed through partial resets and compare every
entry of every collected step, and every entry the env and its reset write.  The lean path runs only where it is known to be
exact: the transform is the graph's :class:`GraphEnvTransform` alone (a transform inserted later,
e.g. synchronous waves, falls back to TorchRL's path), the base env declares ``lean_step = True``
(its ``_step`` writes the reward and every done flag in their spec shapes, and its ``_reset`` fills
every row from ``"_reset"`` alone: the thesis envs of ``envs/``), the tensordict is on the env's
device and carries no ``"_step"`` mask.  ``GraphEnv(..., lean=False)`` (or ``env.lean = False``)
always takes TorchRL's path.
"""
from __future__ import annotations

import torch
from tensordict import TensorDictBase
from torchrl.envs import TransformedEnv

from .._compat import td_get, td_set
from .transforms import GraphEnvTransform

__all__ = ["GraphEnv"]


class GraphEnv(TransformedEnv):
    """``TransformedEnv(env, transform)`` with the lean ``step_and_maybe_reset`` of this module.

    Args:
        env: the base env (``[R, E]``).
        transform: the graph's transforms (:meth:`CompiledGraph.make_transforms`).
        lean: take the lean path where it applies (default ``True``); ``False``: always TorchRL's.
    """

    def __init__(self, env, transform=None, *, lean: bool = True, **kwargs):
        if not isinstance(lean, bool):
            raise ValueError(f"GraphEnv: lean must be True or False, got {lean!r}")
        super().__init__(env, transform, **kwargs)
        self.lean = lean
        self._lean_keys = None

    # ------------------------------------------------------------------ when the lean path applies
    def lean_applies(self, tensordict: TensorDictBase | None = None) -> bool:
        """Whether :meth:`step_and_maybe_reset` takes the lean path (for ``tensordict``, if given)."""
        if not (self.lean and type(self.transform) is GraphEnvTransform
                and getattr(self.base_env, "lean_step", False)
                and self.__dict__.get("_compiled_step_and_maybe_reset") is None):
            return False
        return tensordict is None or (tensordict.device == self.device and "_step" not in tensordict.keys())

    def _keys(self):
        """Key lists of the lean path, read once from the specs (``empty_cache`` clears them)."""
        if self._lean_keys is None or self._lean_keys[0] is not self.transform:
            state = set(self.state_spec.keys(True, True))
            done = list(self.done_keys)
            reward = [k for k in self.reward_keys if k not in state]
            from_next = list(self.observation_spec.keys(True, True)) + done
            self._lean_keys = (self.transform, done, reward, from_next, self.transform.reset_values())
        return self._lean_keys[1:]

    def empty_cache(self):
        self._lean_keys = None
        return super().empty_cache()

    # ------------------------------------------------------------------ the cycle
    def step_and_maybe_reset(self, tensordict: TensorDictBase) -> tuple[TensorDictBase, TensorDictBase]:
        """TorchRL's ``step_and_maybe_reset`` (same results); lean where :meth:`lean_applies`."""
        if not self.lean_applies(tensordict):
            return super().step_and_maybe_reset(tensordict)
        done_keys, reward_keys, from_next, reset_values = self._keys()
        # step: the base env's entries over the policy's ("next", ...) ones (in the policy's own
        # "next" container: it is this cycle's), then the transform
        base = self.base_env._step(tensordict)
        nxt = td_get(tensordict, "next", None)
        if nxt is None:
            nxt = base
        else:
            for key, val in base.items():
                td_set(nxt, key, val)
        nxt = self.transform._step(tensordict, nxt)
        td_set(tensordict, "next", nxt)
        # step_mdp: fresh containers (the collector keeps `tensordict`), entries shared
        out = tensordict.exclude("next", "_reset", *done_keys, *reward_keys).clone(False)
        for key in from_next:
            val = td_get(nxt, key, None)
            if val is not None:
                td_set(out, key, val)
        # partial reset where any env is done
        done = td_get(out, "done")
        if done.any():
            out = self._partial_reset(out, done.clone(), reset_values)
        return tensordict, out

    def _partial_reset(self, out: TensorDictBase, reset: torch.Tensor, reset_values: dict) -> TensorDictBase:
        """TorchRL's ``maybe_reset`` of a step_mdp'ed ``out`` for every entry the reset writes: the base
        env's reset rows and the transform's (``is_init``, reward interface, carried defaults) in, the
        other rows kept.  The entries the reset does not write (the blocks' outputs of the cycle just
        run) keep their values where TorchRL zeroes their reset rows: the graph writes each of them
        before any block reads it (what it reads across cycles is carried), so a collected batch is
        the same entry for entry."""
        sel = out.empty()
        sel.set("_reset", reset)
        fresh = self.base_env._reset(sel)
        if bool(reset.all()):   # TorchRL's merge: a plain update when every env resets
            for key, f in self.transform._reset(sel, fresh).items(True, True):
                td_set(out, key, f)
            return out
        keep = ~reset.reshape(out.batch_size)
        nb, conds = keep.ndim, {}

        def cond(ndim):
            c = conds.get(ndim)
            if c is None:
                c = conds[ndim] = keep.reshape(*keep.shape, *([1] * (ndim - nb)))
            return c

        for key, f in fresh.items(True, True):
            val = td_get(out, key, None)
            td_set(out, key, f if val is None else torch.where(cond(f.ndim), val, f))
        for key, (v, dt) in reset_values.items():
            val = td_get(out, key, None)
            if val is None:
                continue
            # a scalar keeps val's dtype; a differing dtype needs the full tensor to promote alike
            f = torch.tensor(v, dtype=dt, device=val.device)
            if dt != val.dtype:
                f = f.expand(val.shape)
            td_set(out, key, torch.where(cond(val.ndim), val, f))
        return out
