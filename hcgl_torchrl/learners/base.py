"""The learner loop shared by every policy-search learner (MushroomRL-style hooks; docs/learners.md).

:class:`EpisodicLearner` owns the loop of :meth:`observe`: check the induced data, compute the
learner's per-transition fields (:meth:`transition_fields`, e.g. the policy's score at the
parameters that acted), buffer them per run (:class:`~.buffer.EpisodeBuffer`), and when some run
has ``n_episodes`` new complete episodes call :meth:`update` on the dense batch.  ``update`` changes
only the runs marked ``ready`` (an update of run ``r`` reads only run ``r``'s slice).

Episodic returns ``J_i = sum_k gamma^k r_k`` (thesis §3.6) are taken over the block's *decisions*:
for an SMDP induced environment each ``r_k`` is already the reward accumulated between two
decisions (thesis §3.10), so ``gamma`` is the learner's own (1 when an accumulator discounts);
``discount="time"`` uses ``gamma^(env steps since the episode start)`` instead.

When the data completes more than ``n_episodes`` per run, ``observe`` updates once per ``n`` (oldest
episodes first) so nothing piles up.  Statistics returned by :meth:`observe` are per-run tensors
``[R]`` of each run's last update in the call (NaN for runs not updated), plus ``updated [R]``
(bool) and ``updates [R]`` (how many updates each run made).
"""
from __future__ import annotations

import torch

from .buffer import EpisodeBatch, EpisodeBuffer

__all__ = ["EpisodicLearner", "NonFiniteReturnError"]


class NonFiniteReturnError(FloatingPointError):
    """A NaN or infinite reward/return reached a learner (nothing was updated or buffered)."""


class EpisodicLearner:
    """Base class: buffers complete induced episodes per run and updates ready runs.

    Args:
        n_runs: number of runs ``R``.
        n_episodes: episodes per run between two updates (the thesis's "fit every n episodes").
        gamma: discount of the episodic return over the block's decisions.
        discount: ``"decision"`` (``gamma^k``) or ``"time"`` (``gamma^(env steps)``, from ``n_steps``).
    """

    #: transition fields the update needs only summed over each episode (``EpisodeBatch.sums``)
    summed_fields: tuple = ()

    def __init__(self, n_runs: int, n_episodes: int, gamma: float = 1.0, discount: str = "decision"):
        if not 0.0 <= float(gamma) <= 1.0:
            raise ValueError(f"{type(self).__name__}: gamma must be in [0, 1], got {gamma!r}")
        self.n_runs, self.n_episodes, self.gamma = int(n_runs), int(n_episodes), float(gamma)
        self.buffer = EpisodeBuffer(self.n_runs, self.n_episodes, gamma, discount, summed=self.summed_fields)
        self.block: str | None = None
        self.n_updates = torch.zeros(self.n_runs, dtype=torch.long)

    # ------------------------------------------------------------------ hooks
    def transition_fields(self, transitions) -> dict:
        """Per-transition tensors ``[M, ...]`` to buffer (computed when the data arrives)."""
        return {}

    def update(self, batch: EpisodeBatch) -> dict:  # pragma: no cover - abstract
        """Update the runs with ``batch.ready``; return per-run statistics."""
        raise NotImplementedError

    # ------------------------------------------------------------------ the loop
    def observe(self, data) -> dict | None:
        """Consume a block's :class:`~hcgl_torchrl.induced.InducedData`; update the runs that have
        ``n_episodes`` complete episodes; return their statistics (or ``None``)."""
        self._add(data)
        out, count = None, None
        for batch in self.buffer.pop_all():  # several batches' worth of episodes: one update each, oldest first
            stats = self.update(batch)
            count = torch.zeros_like(batch.ready, dtype=torch.long) if count is None else count
            out = stats if out is None else {
                k: torch.where(batch.ready, v, out[k]) if k in out else v for k, v in stats.items()}
            count += batch.ready.long()
        if out is None:
            return None
        self.n_updates += count
        out["updated"] = count > 0
        out["updates"] = count
        return out

    def ingest(self, data) -> EpisodeBatch | None:
        """Check and buffer ``data``; return the next ready batch (removed from the buffer) or ``None``."""
        self._add(data)
        return self.buffer.pop()

    def _add(self, data) -> None:
        self.block = getattr(data, "block", None)
        self._check_finite(data)
        self.buffer.add(data, self.transition_fields(data.transitions) if len(data.transitions) else {})

    def drop_incomplete(self) -> None:
        """Forget buffered transitions of unfinished episodes (called by ``CompiledGraph.reset_induced``:
        episode ids restart with new extractors, so stale partial episodes must not linger)."""
        self.buffer.drop_incomplete()

    def reset(self) -> None:
        """Forget buffered transitions and episodes (call with ``CompiledGraph.reset_induced``)."""
        self.buffer.clear()

    # ------------------------------------------------------------------ helpers
    def _where(self) -> str:
        return f"{type(self).__name__} learner of block {self.block!r}"

    def _check_finite(self, data) -> None:
        for what, td in (("reward", data.transitions), ("return", data.episodes)):
            if not len(td):
                continue
            v = td[what].reshape(len(td), -1)
            bad = ~torch.isfinite(v).all(-1)
            if bool(bad.any()):
                i = int(bad.nonzero()[0, 0])
                runs = sorted(set(td["run"][bad].tolist()))
                raise NonFiniteReturnError(
                    f"{self._where()}: non-finite {what} {v[i].tolist()} in run(s) {runs} (first at env "
                    f"{int(td['batch_index'][i, 1])}, induced episode {int(td['episode'][i])}); nothing was "
                    f"buffered or updated. Check the reward edge of block {self.block!r} (a diverging policy "
                    f"or a reward function returning NaN/inf).")

    def _check_update(self, new: torch.Tensor, ready: torch.Tensor, what: str = "parameters") -> None:
        bad = ready & ~torch.isfinite(new).all(-1)
        if bool(bad.any()):
            raise NonFiniteReturnError(f"{self._where()}: the update gives non-finite {what} in run(s) "
                                       f"{bad.nonzero()[:, 0].tolist()}; parameters left unchanged")

    @staticmethod
    def _per_run(value: torch.Tensor, ready: torch.Tensor) -> torch.Tensor:
        """``[R]`` statistic with NaN where the run was not updated."""
        value = value.detach().double()
        return torch.where(ready, value, torch.full_like(value, float("nan")))

    def _return_stats(self, batch: EpisodeBatch) -> dict:
        J = batch.returns
        return {"J": self._per_run(J.mean(-1), batch.ready),
                "J_std": self._per_run(J.std(-1) if J.shape[1] > 1 else torch.zeros_like(J[:, 0]), batch.ready),
                "length": self._per_run(batch.length.double().mean(-1), batch.ready)}
