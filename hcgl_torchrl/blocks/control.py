"""Control block (thesis §4.1.3 "Control Block"): a policy, an optional learner, local termination.

Per cycle and environment (all masks, no Python branches on data):

* **gate**: a block without alarm inputs decides every cycle; with alarm inputs it decides only
  where an alarm is received or at a reset (``is_init``, or its selector chain was entered);
  elsewhere it holds its last output.  Inside a selector chain it decides only where ``active``.
* **induced episode**: ``n`` counts the transitions started in the current induced episode.  A
  decision where ``n == horizon`` or where ``absorbing(state)`` holds *ends* the episode: that state is
  the episode's terminal state, the block raises its alarm (seen by consumers next cycle) and still
  outputs an action there (thesis: "the control block has to provide an action, even if the subtask
  has been terminated"); its next decision starts a new episode.  Environment absorbing states and
  the horizon end the induced episode too (the induced-environment extraction reads ``next.done``).
* **records** for the learner: ``("hcgl", b, "in")`` (the block's state vector), ``("hcgl", b,
  "out")``, ``("hcgl", b, "decision")``, the carried policy state (per-episode parameters) and the
  policy's own per-cycle records ``("hcgl", b, "rec", name)`` (see below).

Policies: any callable ``policy(state) -> action`` (``nn.Module`` included).  A policy that keeps
per-episode state (black-box learners draw their parameters once per induced episode) implements
``carried() -> {name: Carried}``, ``begin_episode(state_dict, mask) -> state_dict`` and
``act(x, state_dict) -> action``.  A (stateless) policy that must report values computed when it
acted (on-policy losses need the log-probability of the action taken) declares ``records() ->
{name: trailing shape}`` and implements ``act_recorded(x) -> (action, {name: value})``; the block
writes each value to ``("hcgl", b, "rec", name)`` every cycle and the induced extraction returns it
at the decision step as ``transitions["records"][name]``.

Learners: any object with ``observe(data) -> dict | None`` (see
:mod:`hcgl_torchrl.induced`); the block calls it only in training mode and when not ``frozen``.
"""
from __future__ import annotations

from typing import Callable, Protocol, runtime_checkable

import torch

from .. import keys as K
from .._compat import td_get, td_set
from .base import Block, Carried

__all__ = ["ControlBlock", "Learner"]


@runtime_checkable
class Learner(Protocol):
    """The learner protocol: consume a block's induced data, update when enough has arrived, and
    return statistics to log (or ``None``)."""

    def observe(self, data) -> dict | None: ...


class ControlBlock(Block):
    """See the module docstring.

    Args:
        policy: callable ``state -> action`` or a stateful policy (see module docstring).
        learner: an object with ``observe(data)``; ``None`` for a fixed policy.
        horizon: length of the induced episodes (transitions), ``None`` for no horizon.
        absorbing: locally absorbing predicate ``state -> bool [..., 1]``.
        gamma: discount of the induced environment (used for episode returns; 1 when an
            accumulator already discounts).
        out_dim / in_dim: sizes (``out_dim`` inferred by a dry run when omitted; ``in_dim`` read
            from ``policy.in_dim`` when present).
        frozen: no learning, whatever the mode.
    """

    kind = "control"
    accepts_alarms = True

    def __init__(self, policy: Callable, learner: Learner | None = None, horizon: int | None = None,
                 absorbing: Callable | None = None, gamma: float = 1.0, out_dim: int | None = None,
                 in_dim: int | None = None, frozen: bool = False):
        in_dim = in_dim if in_dim is not None else getattr(policy, "in_dim", None)
        out_dim = out_dim if out_dim is not None else getattr(policy, "out_dim", None)
        super().__init__(in_dim=in_dim, out_dim=out_dim)
        if not callable(policy) and not hasattr(policy, "act"):
            raise TypeError(f"ControlBlock: policy must be callable or have act(); got {type(policy).__name__}")
        if learner is not None and not isinstance(learner, Learner):
            raise TypeError(f"ControlBlock: learner must implement observe(data); got {type(learner).__name__}")
        if horizon is not None and (not isinstance(horizon, int) or horizon <= 0):
            raise ValueError(f"ControlBlock: horizon must be a positive int or None, got {horizon!r}")
        self.policy, self.learner = policy, learner
        self.horizon, self.absorbing, self.gamma = horizon, absorbing, float(gamma)
        self.frozen = frozen
        self._stateful = hasattr(policy, "act") and hasattr(policy, "begin_episode")
        self._records = dict(policy.records()) if callable(getattr(policy, "records", None)) else {}
        if self._records and (self._stateful or not callable(getattr(policy, "act_recorded", None))):
            raise TypeError(f"ControlBlock: policy {type(policy).__name__} declares records() {sorted(self._records)} "
                            f"but has no act_recorded(x) -> (action, records) (stateful policies cannot record)")

    # ------------------------------------------------------------------ wiring
    @property
    def raises_alarm(self) -> bool:
        """Only a block with local termination (a horizon or an absorbing predicate) ends induced
        episodes of its own, so only such a block raises (and carries) an alarm."""
        return self.horizon is not None or self.absorbing is not None

    @property
    def _counts(self) -> bool:
        """Whether the block carries ``n`` (transitions in the current induced episode)."""
        return self.raises_alarm or self._stateful

    def policy_carried(self) -> dict[str, Carried]:
        return dict(self.policy.carried()) if self._stateful else {}

    def carried(self):
        c = {"out": Carried((self.out_dim,))}
        if self._counts:
            c["n"] = Carried((1,), torch.int64)
        c.update({f"policy/{k}": v for k, v in self.policy_carried().items()})
        return c

    def record_keys(self) -> dict[str, tuple]:
        """The policy's per-cycle records: ``{name: ("hcgl", b, "rec", name)}``."""
        return {k: (*K.record_key(self.name, "rec"), k) for k in self._records}

    def extra_out_keys(self):
        return [K.record_key(self.name, "in"), K.record_key(self.name, "decision"), *self.record_keys().values()]

    def policy_state_keys(self) -> dict[str, tuple]:
        return {k: self.carried_key(f"policy/{k}") for k in self.policy_carried()}

    def dry_run_out_dim(self, in_dims, dtype):
        x = torch.zeros(1, int(sum(in_dims)), dtype=dtype)
        with torch.no_grad():
            if self._stateful:
                st = {k: torch.full((1, *c.shape), c.default, dtype=c.dtype or dtype)
                      for k, c in self.policy_carried().items()}
                st = self.policy.begin_episode(st, torch.ones(1, 1, dtype=torch.bool))
                return int(self.policy.act(x, st).shape[-1])
            return int(self.policy(x).shape[-1])

    @property
    def learning(self) -> bool:
        """Whether ``learn`` passes data to the learner (training mode, not frozen, has a learner)."""
        return self.training and not self.frozen and self.learner is not None

    # ------------------------------------------------------------------ control cycle
    def forward(self, td):
        x = self._inputs(td)
        held = td_get(td, K.out_key(self.name))
        td_set(td, K.record_key(self.name, "in"), x)
        if self._terminal(td):  # terminal cycle of a done step: no decision, hold
            td_set(td, K.out_key(self.name), held)
            td_set(td, K.record_key(self.name, "decision"), torch.zeros_like(td_get(td, K.IS_INIT_KEY)))
            return td
        reset = self._reset_mask(td)
        alarm = self._alarm_in(td)
        decision = torch.ones_like(reset) if alarm is None else reset | alarm
        active = self._active(td)
        if active is not None:
            decision = decision & active
        if self._counts:
            n_old = td_get(td, self.carried_key("n"))
            n_prev = torch.where(reset, torch.zeros_like(n_old), n_old)
            end = torch.zeros_like(decision)
            if self.horizon is not None:
                end = n_prev >= self.horizon
            if self.absorbing is not None:
                end = end | self.absorbing(x).reshape(decision.shape).to(torch.bool)
            end = end & decision
            begin = decision & (n_prev == 0)
        if self._stateful:
            st_old = {k: td_get(td, key) for k, key in self.policy_state_keys().items()}
            st = self.policy.begin_episode(dict(st_old), begin)
            for k in st_old:
                st[k] = self._set_carried(td, f"policy/{k}", st[k], old=st_old[k])
            action = self.policy.act(x, st)
        elif self._records:
            action, rec = self.policy.act_recorded(x)
            for k, key in self.record_keys().items():
                td_set(td, key, rec[k])
        else:
            action = self.policy(x)
        out = torch.where(decision, action, held)
        self._set_carried(td, "out", out, old=held)
        if self._counts:
            n_new = torch.where(decision, torch.where(end, torch.zeros_like(n_prev), n_prev + 1), n_prev)
            self._set_carried(td, "n", n_new, old=n_old)
        td_set(td, K.out_key(self.name), out)
        td_set(td, K.record_key(self.name, "decision"), decision)
        if self.raises_alarm:
            td_set(td, K.nxt(K.alarm_key(self.name)), end)
        return td
