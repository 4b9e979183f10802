"""Reward accumulator block (thesis §4.1.3 "Reward Accumulator Block").

Cycle ``t`` adds the reward ``r_t`` on its data input to the running value and outputs it; when an
alarm is received (or at a reset) the output still *includes* ``r_t`` (it closes the previous
decision's reward) and the carried value restarts from zero, so that the block that decided at
``t_k`` reads, at its next decision ``t_{k+1}``, the reward of ``r_{t_k+1} .. r_{t_{k+1}}``:

* ``"discounted"``: ``sum_j gamma^j r_{t_k+1+j}`` (gamma raised to the steps since the decision),
* ``"episode_discounted"``: ``sum_j gamma^(t_k+j) r_{t_k+1+j}``, gamma raised to the steps since the
  *episode* started: the discount is not restarted at a decision, so with an undiscounted high
  level the rewards of an episode's decisions add up to the environment's discounted return.  This is
  the original code's accumulator (its ``reward_accumulator_block`` keeps ``df`` across alarms),
* ``"sum"``: plain sum, ``"mean"``: the mean over the steps.

It exposes ``("hcgl", name, "steps")``: the number of rewards accumulated in the output (the ``N`` of
SMDP targets ``gamma^N``).  Departure: the first cycle after an environment reset has no reward
(the reward interface holds 0 there) and is not counted in ``steps``.
"""
from __future__ import annotations

import torch

from .. import keys as K
from .._compat import td_get, td_set
from .base import Block, Carried

__all__ = ["RewardAccumulator"]

MODES = ("discounted", "episode_discounted", "sum", "mean")


class RewardAccumulator(Block):
    kind = "accumulator"
    accepts_alarms = True

    def __init__(self, mode: str = "discounted", gamma: float = 1.0):
        if mode not in MODES:
            raise ValueError(f"RewardAccumulator: mode must be one of {MODES}, got {mode!r}")
        if not 0.0 <= gamma <= 1.0:
            raise ValueError(f"RewardAccumulator: gamma must lie in [0, 1], got {gamma}")
        super().__init__(in_dim=1, out_dim=1)
        self.mode, self.gamma = mode, float(gamma)

    def carried(self):
        c = {"sum": Carried((1,)), "steps": Carried((1,), torch.int64)}
        if self.mode == "episode_discounted":
            c["episode_steps"] = Carried((1,), torch.int64)
        return c

    def extra_out_keys(self):
        return [K.record_key(self.name, "steps")]

    def forward(self, td):
        r = self._inputs(td)
        s_old, n_old = td_get(td, self.carried_key("sum")), td_get(td, self.carried_key("steps"))
        init = td_get(td, K.IS_INIT_KEY)
        # the first cycle of an episode carries no reward: start from zero there
        s_prev = torch.where(init, torch.zeros_like(s_old), s_old)
        n_prev = torch.where(init, torch.zeros_like(n_old), n_old)
        counted = ~init
        if self.mode == "episode_discounted":
            e_old = td_get(td, self.carried_key("episode_steps"))
            e_prev = torch.where(init, torch.zeros_like(e_old), e_old)
            d_prev = self.gamma ** e_prev.to(s_old.dtype)  # gamma^(steps since the episode began)
            self._set_carried(td, "episode_steps", e_prev + counted.long(), old=e_old)
        else:
            gamma = self.gamma if self.mode == "discounted" else 1.0
            d_prev = gamma ** n_prev.to(s_old.dtype)  # gamma^(steps since the decision)
        s = s_prev + torch.where(counted, d_prev * r, torch.zeros_like(r))
        n = n_prev + counted.long()
        if self.mode == "mean":
            out = s / n.clamp(min=1).to(s.dtype)
        else:
            out = s
        reset = self._reset_mask(td)
        alarm = self._alarm_in(td)
        if alarm is not None and not self._terminal(td):
            reset = reset | alarm
        self._set_carried(td, "sum", torch.where(reset, torch.zeros_like(s), s), old=s_old)
        self._set_carried(td, "steps", torch.where(reset, torch.zeros_like(n), n), old=n_old)
        td_set(td, K.out_key(self.name), out)
        td_set(td, K.record_key(self.name, "steps"), n)
        return td
