"""Environment-episode statistics from collected batches: discounted return J and length L.

An epoch's evaluation (thesis §4.3) reports, per run, the mean discounted return and the mean
length of its evaluation episodes.  :class:`EpisodeTracker` turns successive ``[R, E, T]`` batches
into completed episodes (vectorised segmented sums over time; episodes straddling batches are carried)
and counts them per run.

Which episodes an evaluation averages matters: with ``E`` environments per run restarting as soon as
an episode ends, the first ``n`` episodes to *end* over-represent short ones (on ship steering the
ones that leave the field early or cross the gate fast, never the ones that wander until the
horizon).  The original code ran its ``n`` evaluation episodes one after the other, so every episode
it started counted.  :meth:`EpisodeTracker.summary` therefore takes each run's first ``n`` episodes
in *start* order (ties: environment index), and :meth:`EpisodeTracker.first_started_done` says when
they have all ended.
"""
from __future__ import annotations

import torch
from tensordict import TensorDictBase

from .waves import IDLE_KEY

__all__ = ["EpisodeTracker"]


class EpisodeTracker:
    """Completed environment episodes per run, in time order.

    Args:
        batch_size: the env batch shape ``[R, E]`` (runs first).
        gamma: the environment's discount for J.
        device: the batches' device (the open episodes' sums are kept there; completed episodes
            are host-side lists, read once per batch).
    """

    def __init__(self, batch_size, gamma: float, dtype=torch.float64, device=None):
        self.R, self.E = int(batch_size[0]), int(batch_size[1]) if len(batch_size) > 1 else 1
        self.gamma, self.dtype = float(gamma), dtype
        N = self.R * self.E
        self._ret = torch.zeros(N, dtype=dtype, device=device)   # discounted return of the open episode
        self._len = torch.zeros(N, dtype=torch.long, device=device)
        self._t = 0                                 # steps seen (the open episode started at _t - _len)
        self.returns = [[] for _ in range(self.R)]      # completed episodes of each run, in end order
        self.lengths = [[] for _ in range(self.R)]
        self.starts = [[] for _ in range(self.R)]       # their start keys: start step * E + env index

    def counts(self) -> torch.Tensor:
        return torch.tensor([len(r) for r in self.returns])

    def update(self, batch: TensorDictBase) -> None:
        T = batch.batch_size[-1]
        r = batch.get(("next", "reward"))[..., 0].reshape(-1, T).to(self.dtype)
        done = batch.get(("next", "done"))[..., 0].reshape(-1, T)
        N = r.shape[0]
        ar = torch.arange(T, device=done.device).expand(N, T)
        start = torch.zeros_like(done)
        start[:, 1:] = done[:, :-1]
        first_seg = torch.cumsum(start.long(), -1) == 0         # still the episode open at batch start
        s = torch.cummax(torch.where(start, ar, torch.zeros_like(ar)), -1).values  # segment start index
        k = ar - s + torch.where(first_seg, self._len.unsqueeze(-1), torch.zeros_like(ar))
        contrib = (self.gamma ** k.to(self.dtype)) * r
        cs = torch.cumsum(contrib, -1)
        before = torch.where(s > 0, torch.gather(cs, 1, (s - 1).clamp(min=0)), torch.zeros_like(cs))
        seg = cs - before + torch.where(first_seg, self._ret.unsqueeze(-1), torch.zeros_like(cs))
        rows, cols = done.nonzero(as_tuple=True)
        idle = batch.get(IDLE_KEY, None)
        if idle is not None:          # an idle stretch of synchronous waves is no episode (runtime/waves)
            real = ~idle[..., 0].reshape(-1, T)[rows, cols]
            rows, cols = rows[real], cols[real]
        runs = rows // self.E
        rets, lens = seg[rows, cols], (k[rows, cols] + 1)
        keys = (self._t + cols - lens + 1) * self.E + rows % self.E   # start step * E + env index
        order = torch.argsort(cols * N + rows, stable=True)  # time order (ties: row order)
        for run, ret, ln, key in zip(runs[order].tolist(), rets[order].tolist(), lens[order].tolist(),
                                     keys[order].tolist()):
            self.returns[run].append(ret)
            self.lengths[run].append(ln)
            self.starts[run].append(key)
        self._ret = seg[:, -1]   # the open episode at the batch end (zeroed if it just ended)
        self._len = k[:, -1] + 1
        self._ret = torch.where(done[:, -1], torch.zeros_like(self._ret), self._ret)
        self._len = torch.where(done[:, -1], torch.zeros_like(self._len), self._len)
        self._t += T

    def first_started_done(self, n: int) -> bool:
        """Whether every run's first ``n`` episodes in start order have ended (an episode that
        started before every open one has ended, since each environment has one open episode)."""
        open_keys = ((self._t - self._len) * self.E + torch.arange(self.R * self.E, device=self._len.device) % self.E).reshape(self.R, self.E)
        first_open = open_keys.min(-1).values.tolist()
        return all(sum(k < f for k in keys) >= n for keys, f in zip(self.starts, first_open))

    def picked(self, n: int, order: str = "start") -> tuple[list[list[float]], list[list[int]]]:
        """Each run's first ``n`` episodes in ``order`` as ``(returns, lengths)``, lists ``[R][n]``:
        ``"start"`` (the default, unbiased; all of them must have ended, see
        :meth:`first_started_done`) or ``"end"`` (the first ``n`` to end, biased to short ones)."""
        if order not in ("start", "end"):
            raise ValueError(f"EpisodeTracker: order must be 'start' or 'end', got {order!r}")
        if int(self.counts().min()) < n:
            raise RuntimeError(f"EpisodeTracker: some run has fewer than {n} completed episodes "
                               f"({self.counts().tolist()})")
        if order == "start" and not self.first_started_done(n):
            raise RuntimeError(f"EpisodeTracker: some run's first {n} started episodes have not all ended yet")
        pick = [sorted(range(len(k)), key=k.__getitem__)[:n] if order == "start" else range(n) for k in self.starts]
        return ([[r[i] for i in p] for r, p in zip(self.returns, pick)],
                [[x[i] for i in p] for x, p in zip(self.lengths, pick)])

    def summary(self, n: int, order: str = "start") -> tuple[torch.Tensor, torch.Tensor]:
        """Per run mean J and mean L (``[R]`` each) over its first ``n`` episodes in ``order``
        (:meth:`picked`)."""
        rets, lens = self.picked(n, order)
        J = torch.tensor([sum(r) / n for r in rets], dtype=self.dtype)
        L = torch.tensor([sum(x) / n for x in lens], dtype=self.dtype)
        return J, L
