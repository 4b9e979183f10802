"""Synchronous waves: the original's one-environment-per-run protocol with ``E`` environments per run.

The original code ran one environment per run, so a learner that fits every ``n`` episodes saw ``n``
consecutive episodes of one parameter version, whatever their lengths.  With ``E`` environments per
run restarting as soon as their episode ends (the trainer's default), the episodes reach the learners
in completion order, short ones first, and a fit mixes parameter versions (docs/train.md, "Known
limitation").  :class:`SynchronousWaves` removes both, at the price of idle environments:

* an environment whose episode has ended *idles*: its state is frozen, its reward is 0, it is not
  done, and the root key ``"wave_idle"`` says so;
* once every environment of its run (the last batch dimension) has ended, and at the next multiple of
  ``quantum`` steps (the collector's batch length, so the learners have updated on the whole wave),
  the run's idle environments are truncated; the collector resets them, and the run's next wave
  starts together;
* with a ``quota`` of waves (``start(quantum, quota)``; the trainer gives ``ceil(episodes / E)``), a
  run that has run its quota idles until the phase ends, as the original's run stopped after its
  episodes: every run then learns from exactly its quota of episodes per phase, where a fast run
  would otherwise keep running waves, and updating, until the slowest run is done.

The same transform has a second mode, *idle after quota* (``start_async(quota)``, the trainer's
``idle_after_quota``): environments restart as soon as their episode ends, as in the trainer's
default, until their run has *started* ``quota`` episodes in the phase; from then on an environment
whose episode ends idles (as above) until the phase ends.  The started episodes are counted in start
order with ties broken by environment index, the order in which the episode tracker picks evaluation
episodes: the ``E`` episodes at the phase's first step (environments ``0 .. quota - 1`` only when
``quota < E``; the others idle from the first step), then, at each step, the restarts of the
environments whose episode just ended, lowest environment index first, while the run is under its
quota.  Every run thus completes exactly its ``quota`` first-started episodes and nothing else, and
the phase ends once the slowest run's last one has ended.

The idle stretch is a fake episode for TorchRL.  :class:`~hcgl_torchrl.runtime.episodes.EpisodeTracker`
skips episodes that end on an idle step, and the induced extractor (:mod:`hcgl_torchrl.induced`) makes
no decision on idle steps, so learners never see them.  The base environment must be stateless in the
TorchRL sense (its state is its observation keys, as every ``envs/`` environment): an idle step copies
them from the step's input.  Training phases only (``Trainer(synchronous=True)`` or
``Trainer(idle_after_quota=True)``); inactive, the transform only writes ``"wave_idle" = False``.
Idle environments are masked, not skipped: the tensor program still steps them (at the cost of an
active one) and throws their step away.
"""
from __future__ import annotations

import torch
from tensordict import TensorDictBase
from torchrl.data import Categorical
from torchrl.envs import Transform

from ..keys import WAVE_IDLE_KEY as IDLE_KEY

__all__ = ["IDLE_KEY", "SynchronousWaves"]


class SynchronousWaves(Transform):
    """See the module docstring.  Put it first in the env's transforms (before the graph's reward
    interface, which must read the zeroed reward)."""

    def __init__(self):
        super().__init__(in_keys=[], out_keys=[IDLE_KEY])
        self.active, self.quantum, self.clock, self.quota = False, 1, 0, None
        self.mode = "waves"                           # or "async": idle after quota (start_async)
        self.waves_run: torch.Tensor | None = None    # [*B[:-1]]: waves (async: episodes) started by each run
        self.waiting: torch.Tensor | None = None      # [*B]: the environment idles
        self._released: torch.Tensor | None = None    # [*B]: its run's wave ended at the last step
        self._state_keys = None

    def start(self, quantum: int, quota: int | None = None) -> None:
        """Turn waves on for a phase whose collector batches are ``quantum`` steps long; each run runs
        at most ``quota`` waves (``None``: no limit)."""
        if not isinstance(quantum, int) or quantum <= 0:
            raise ValueError(f"SynchronousWaves: quantum must be a positive int (steps per batch), got {quantum!r}")
        if quota is not None and (not isinstance(quota, int) or isinstance(quota, bool) or quota <= 0):
            raise ValueError(f"SynchronousWaves: quota must be a positive int (waves per run) or None, got {quota!r}")
        self.active, self.quantum, self.clock, self.quota, self.mode = True, quantum, 0, quota, "waves"
        self.waiting = self._released = self.waves_run = None

    def start_async(self, quota: int) -> None:
        """Turn idle-after-quota on for a phase (module docstring): each run's environments restart
        freely until the run has started ``quota`` episodes; then an environment whose episode ends
        idles until :meth:`stop`."""
        if not isinstance(quota, int) or isinstance(quota, bool) or quota <= 0:
            raise ValueError(f"SynchronousWaves.start_async: quota must be a positive int (episodes per run), "
                             f"got {quota!r}")
        self.active, self.quantum, self.clock, self.quota, self.mode = True, 1, 0, quota, "async"
        self.waiting = self._released = self.waves_run = None

    def stop(self) -> None:
        self.active, self.mode = False, "waves"
        self.waiting = self._released = self.waves_run = None

    def _flag(self, value: torch.Tensor) -> torch.Tensor:
        return value.unsqueeze(-1)

    def _reset(self, tensordict, tensordict_reset: TensorDictBase) -> TensorDictBase:
        B = tensordict_reset.batch_size
        mask = tensordict.get("_reset", None) if tensordict is not None else None
        dev = tensordict_reset.device
        if self.active and self.mode == "async":
            self._reset_async(B, None if self.waiting is None else mask, dev)
        elif not self.active or self.waiting is None or mask is None:
            self.waiting = torch.zeros(B, dtype=torch.bool, device=dev)
            self.waves_run = torch.ones(B[:-1], dtype=torch.int64, device=dev)
        else:
            m = mask.reshape(B)
            released = self._released if self._released is not None else torch.zeros_like(m)
            # a real episode that ended starts idling; an idle one whose run's wave ended starts afresh
            self.waiting = torch.where(m, ~released, self.waiting)
        tensordict_reset.set(IDLE_KEY, self._flag(self.waiting))   # all False when inactive
        return tensordict_reset

    def _step(self, tensordict: TensorDictBase, next_tensordict: TensorDictBase) -> TensorDictBase:
        B = next_tensordict.batch_size
        if not self.active or self.waiting is None:
            next_tensordict.set(IDLE_KEY, torch.zeros((*B, 1), dtype=torch.bool, device=next_tensordict.device))
            return next_tensordict
        w = self.waiting
        w1 = self._flag(w)
        if self._state_keys is None:
            self._state_keys = list(self.parent.base_env.full_observation_spec.keys(True, True))
        for key in self._state_keys:                 # idle: the state does not move
            nxt = next_tensordict.get(key)
            next_tensordict.set(key, torch.where(w.reshape(*B, *([1] * (nxt.ndim - len(B)))), tensordict.get(key), nxt))
        r = next_tensordict.get("reward")
        next_tensordict.set("reward", torch.where(w1, torch.zeros_like(r), r))
        term = next_tensordict.get("terminated") & ~w1
        trunc = next_tensordict.get("truncated") & ~w1
        if self.mode == "async":                     # idle until the phase ends: no release
            next_tensordict.set("terminated", term)
            next_tensordict.set("truncated", trunc)
            next_tensordict.set("done", term | trunc)
            next_tensordict.set(IDLE_KEY, w1)
            return next_tensordict
        ended = (term | trunc).reshape(B)
        self.clock += 1
        boundary = self.clock % self.quantum == 0
        run_done = (w | ended).all(-1, keepdim=True).expand(B)
        release = run_done & boundary
        if self.quota is not None:                   # a run that has run its quota stays idle
            release = release & (self.waves_run < self.quota).unsqueeze(-1)
        self.waves_run = self.waves_run + release[..., 0].long()
        trunc = trunc | self._flag(release & w)
        next_tensordict.set("terminated", term)
        next_tensordict.set("truncated", trunc)
        next_tensordict.set("done", term | trunc)
        self._released = release
        self.waiting = w & ~release
        next_tensordict.set(IDLE_KEY, self._flag(self.waiting))
        return next_tensordict

    def _reset_async(self, B, mask, dev) -> None:
        """Idle after quota: which environments restart and which idle (module docstring).  ``mask``
        ``None``: the phase's first reset, where environments ``0 .. quota - 1`` of each run start."""
        E = B[-1]
        if mask is None:
            self.waiting = (torch.arange(E, device=dev) >= self.quota).expand(B).clone()
            self.waves_run = torch.full(B[:-1], min(E, self.quota), dtype=torch.int64, device=dev)
            return
        m = mask.reshape(B)
        # the ended environments of a run restart in environment order while the run is under its quota
        rank = torch.cumsum(m.long(), -1)
        restart = m & (rank <= (self.quota - self.waves_run).unsqueeze(-1))
        self.waves_run = self.waves_run + restart.sum(-1)
        self.waiting = torch.where(m, ~restart, self.waiting)

    def transform_observation_spec(self, observation_spec):
        B = observation_spec.shape
        observation_spec[IDLE_KEY] = Categorical(2, shape=(*B, 1), dtype=torch.bool, device=observation_spec.device)
        return observation_spec

    def forward(self, tensordict):  # outside an env: no-op
        return tensordict
