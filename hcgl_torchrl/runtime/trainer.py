"""The epoch loop of the thesis experiments (§4.3): train episodes with learning, then evaluation.

Epoch 0 evaluates the initial agent; each later epoch runs ``train_episodes`` environment episodes
per run with learning on, then ``eval_episodes`` per run with learning off, and records per run the
mean discounted return J and mean length L of the evaluation episodes.  Data comes from a TorchRL
``Collector`` driving the compiled graph over ``graph.wrap_env(env)`` in ``[R, E, T]`` batches;
every environment restarts as soon as its episode ends, and a phase ends when every run has
completed its episode quota.  By default a run done early keeps collecting and learning until the
slowest run is done (more episodes than its quota: a departure from the thesis protocol).  With
``idle_after_quota`` a training phase gives each run exactly its ``train_episodes`` first-started
episodes: once a run has started them, an environment of it whose episode ends idles until the phase
ends (:meth:`~hcgl_torchrl.runtime.waves.SynchronousWaves.start_async`).  In synchronous waves a run
idles after its waves instead.  Evaluation averages each run's first ``eval_episodes`` episodes in
*start* order and runs until they have all ended: the first ones to end would favour short episodes
(:mod:`~hcgl_torchrl.runtime.episodes`).

``freeze={block: n}`` keeps control block ``block`` from learning in training epochs 1..n (its
policy still acts and explores; thesis §4.3.2: the Segway's high level is not updated for the first
two epochs); the block's own ``frozen`` is restored after each of those phases.

Departures: the original code ran one environment per run, one run per process, in synchronised
episodes.  Restarting each environment as soon as its episode ends and counting completed episodes
per run saves the steps that synchronised episodes spend waiting for the longest one; it biases what
learners see towards short episodes (docs/train.md), which ``synchronous=True``
(:mod:`~hcgl_torchrl.runtime.waves`) removes (both on ship steering: docs/ship_steering.md,
"Synchronous waves").
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field

import torch
from tensordict import TensorDictBase
from torchrl.collectors import Collector

from ..io.blocks import add_next_inputs
from .episodes import EpisodeTracker
from .waves import IDLE_KEY, SynchronousWaves

__all__ = ["Trainer", "EpochResult"]


@dataclass
class EpochResult:
    epoch: int
    J: torch.Tensor            # [R]
    L: torch.Tensor            # [R]
    learner_stats: dict = field(default_factory=dict)   # block -> {stat: float or [R] tensor}
    env_steps: int = 0         # environment steps the epoch's phases stepped, idle ones included
    wall_s: float = 0.0
    idle_steps: int = 0        # of which idle (no environment's step: waves, idle after quota)


class Trainer:
    """Runs epochs of an agent (a :class:`CompiledGraph`) on an env mapped onto ``[R, E]``.

    Args:
        env: any TorchRL env the runs rule takes (:mod:`~hcgl_torchrl.graph.runs`: ``[R, E]`` as is,
            ``[E]`` -> ``[1, E]`` or ``[agent.runs, E // agent.runs]``, ``[]`` -> ``[1, 1]``); wrapped by
            ``agent.wrap_env``, and ``R``, ``E`` are read from the mapped shape.
        agent: the compiled control graph (policy + learners).
        train_episodes / eval_episodes: episodes per run and epoch.
        steps_per_batch: the ``T`` of each collector batch.
        gamma: discount of J; by default the env's ``gamma`` attribute (an error says to pass it when
            the env has none).
        freeze: ``{control block name: n}``: no learning for that block in training epochs ``1..n``.
        synchronous: train in synchronous waves (:mod:`~hcgl_torchrl.runtime.waves`): each run's
            environments run one episode each and restart together, as the original's one
            environment per run, each run ``ceil(train_episodes / E)`` waves per epoch and then idle
            (so it learns from that many episodes, as the original's run); evaluation is unchanged.
        idle_after_quota: in training phases (without ``synchronous``), a run that has started its
            ``train_episodes`` episodes idles each environment when its episode ends, until the phase
            ends: every run learns from exactly its first ``train_episodes`` started episodes.
            Evaluation never idles: its phase ends when every run's first-started episodes have
            ended either way, and J already averages exactly those.
    """

    def __init__(self, env, agent, *, train_episodes: int, eval_episodes: int, steps_per_batch: int = 100,
                 gamma: float | None = None, max_batches_per_phase: int = 100_000, freeze: dict | None = None,
                 synchronous: bool = False, idle_after_quota: bool = False):
        for name, v in (("train_episodes", train_episodes), ("eval_episodes", eval_episodes),
                        ("steps_per_batch", steps_per_batch)):
            if not isinstance(v, int) or v < (0 if name == "train_episodes" else 1):
                raise ValueError(f"Trainer: {name} must be a positive int, got {v!r}")
        for name, v in (("synchronous", synchronous), ("idle_after_quota", idle_after_quota)):
            if not isinstance(v, bool):
                raise ValueError(f"Trainer: {name} must be true or false, got {v!r}")
        if gamma is None and not hasattr(env, "gamma"):
            raise ValueError(f"Trainer: the env ({type(env).__name__}) has no gamma attribute for the discounted "
                             f"return J; pass Trainer(..., gamma=0.99) (or set env.gamma)")
        self.env, self.agent = env, agent
        self.tenv = agent.wrap_env(env)          # the runs rule: refuses a shape it cannot map, with the fix
        self.synchronous, self.idle_after_quota = synchronous, idle_after_quota
        self.waves = SynchronousWaves() if synchronous or idle_after_quota else None
        if self.waves is not None:                   # first: the graph's reward interface reads its zeros
            self.tenv.insert_transform(0, self.waves)
        self.R, self.E = int(self.tenv.batch_size[0]), int(self.tenv.batch_size[1])
        self.train_episodes, self.eval_episodes = train_episodes, eval_episodes
        self.T = steps_per_batch
        self.gamma = float(env.gamma if gamma is None else gamma)
        self.max_batches = max_batches_per_phase
        self.env_steps = 0       # environment steps stepped, idle ones included (what the tensor program ran)
        self.idle_steps = 0      # of which idle (waves or idle after quota): no environment's step
        self.last_eval_batches: list[TensorDictBase] = []
        self.freeze = dict(freeze or {})
        blocks = agent.control_blocks()
        for name, n in self.freeze.items():
            if name not in blocks:
                raise ValueError(f"Trainer: freeze names {name!r}, which is not a control block of the agent; "
                                 f"control blocks: {sorted(blocks)}")
            if not isinstance(n, int) or isinstance(n, bool) or n < 0:
                raise ValueError(f"Trainer: freeze[{name!r}] must be an int >= 0 (training epochs without "
                                 f"learning), got {n!r}")

    # ------------------------------------------------------------------ one phase
    def _phase(self, n_episodes: int, learn: bool, keep_batches: bool = False):
        """Collect until every run has ``n_episodes`` episodes: in training the first to end (with
        ``idle_after_quota`` the only ones: its first ``n_episodes`` to start), in evaluation its first
        ``n_episodes`` to *start*, all ended (unbiased, see runtime/episodes)."""
        self.agent.train(learn)
        self.agent.reset_induced()
        tracker = EpisodeTracker(self.tenv.batch_size, self.gamma, device=self.tenv.device)
        stats: dict = {}
        kept = []
        if n_episodes == 0:
            return tracker, stats, kept
        # device=env.device: with the default (policy/storing devices None) TorchRL casts the whole
        # carrier with .to(env_device) on every step, a visible part of a ship-steering control cycle
        if learn and self.synchronous:
            # training in synchronous waves, one per batch boundary, each run exactly its quota of them
            self.waves.start(self.T, quota=-(-n_episodes // self.E))
        elif learn and self.idle_after_quota:
            # each run's first n_episodes started episodes, then its environments idle
            self.waves.start_async(n_episodes)
        # track_traj_ids=False: nothing here reads ("collector", "traj_ids"), and keeping them costs a copy
        # and an update per step
        collector = Collector(self.tenv, self.agent, frames_per_batch=self.R * self.E * self.T, total_frames=-1,
                              auto_register_policy_transforms=False, device=self.tenv.device, track_traj_ids=False)
        try:
            for i, batch in enumerate(collector):
                self.env_steps += batch.numel()
                if self.waves is not None and self.waves.active:
                    self.idle_steps += int(batch.get(IDLE_KEY).sum())
                if learn:
                    for blk, s in self.agent.learn(batch).items():
                        stats.setdefault(blk, []).append(s)
                tracker.update(batch)
                if keep_batches:
                    kept.append(batch.exclude("collector"))
                if int(tracker.counts().min()) >= n_episodes and (learn or tracker.first_started_done(n_episodes)):
                    break
                if i + 1 >= self.max_batches:
                    raise RuntimeError(f"phase did not complete {n_episodes} episodes per run within "
                                       f"{self.max_batches} batches of {self.T} steps (counts "
                                       f"{tracker.counts().tolist()}); raise trainer.max_batches_per_phase")
        finally:
            collector.shutdown()
            if self.waves is not None:
                self.waves.stop()
        return tracker, stats, kept

    def evaluate(self, epoch: int, keep_batches: bool = False) -> EpochResult:
        t0, steps0, idle0 = time.perf_counter(), self.env_steps, self.idle_steps
        tracker, _, kept = self._phase(self.eval_episodes, learn=False, keep_batches=keep_batches)
        # with each control block's next input, so that its induced episodes can be read back (io.blocks)
        self.last_eval_batches = add_next_inputs(self.agent, kept)
        J, L = tracker.summary(self.eval_episodes)
        return EpochResult(epoch, J, L, env_steps=self.env_steps - steps0, wall_s=time.perf_counter() - t0,
                           idle_steps=self.idle_steps - idle0)

    def evaluation_episodes(self, n: int | None = None) -> tuple[list[list[float]], list[list[int]]]:
        """One evaluation phase (learning off) of ``n`` episodes per run (default ``eval_episodes``);
        returns each run's episodes that :meth:`evaluate` averages, ``(returns, lengths)`` as lists
        ``[R][n]`` in start order.  For looking at the distribution behind J and L (e.g. how many
        episodes reach the horizon: ``python -m hcgl_torchrl.runtime.evaluate``)."""
        n = self.eval_episodes if n is None else n
        if isinstance(n, bool) or not isinstance(n, int) or n < 1:
            raise ValueError(f"Trainer.evaluation_episodes: n must be a positive int, got {n!r}")
        tracker, _, _ = self._phase(n, learn=False)
        return tracker.picked(n)

    def train_epoch(self, epoch: int, keep_batches: bool = False) -> EpochResult:
        """Training episodes (learning on), then the evaluation of epoch ``epoch``."""
        t0, steps0, idle0 = time.perf_counter(), self.env_steps, self.idle_steps
        held = {name: self.agent.block(name).frozen for name, n in self.freeze.items() if epoch <= n}
        for name in held:
            self.agent.block(name).frozen = True
        try:
            _, stats, _ = self._phase(self.train_episodes, learn=True)
        finally:  # outside its frozen epochs a block keeps its own setting (and checkpoints hold it)
            for name, was in held.items():
                self.agent.block(name).frozen = was
        res = self.evaluate(epoch, keep_batches=keep_batches)
        res.learner_stats = _merge_stats(stats)
        res.wall_s = time.perf_counter() - t0
        res.env_steps, res.idle_steps = self.env_steps - steps0, self.idle_steps - idle0
        return res


def _merge_stats(stats: dict) -> dict:
    """Average each learner statistic over the updates of the epoch, per run when it is an ``[R]``
    tensor (NaN entries, i.e. runs not updated in that call, are skipped); ``updated`` becomes the
    number of updates."""
    out = {}
    for blk, items in stats.items():
        keys = {k for s in items for k in s}
        merged = {}
        for k in sorted(keys):
            # on the host: the epoch's statistics go to metrics.csv and the logger (the phase's end)
            vals = [v.detach().cpu() if torch.is_tensor(v) else torch.tensor(float(v))
                    for v in (s[k] for s in items if k in s)]
            try:
                stacked = torch.stack([v.to(torch.float64) for v in vals])
            except RuntimeError:
                stacked = torch.tensor([float(v.to(torch.float64).nanmean()) for v in vals])
            merged["n_updates" if k == "updated" else k] = stacked.sum(0) if k == "updated" else stacked.nanmean(0)
        out[blk] = merged
    return out
