"""Environment-episode statistics from collected batches: discounted return J and length L.

An epoch's evaluation (thesis §4.3) reports, per run, the mean discounted return and the mean
length of its evaluation episodes.  :class:`EpisodeTracker` turns successive ``[R, E, T]`` batches
into completed episodes (vectorised segmented sums over time; episodes straddling batches are carried)
and counts them per run.
"""
from __future__ import annotations

import torch
from tensordict import TensorDictBase

__all__ = ["EpisodeTracker"]


class EpisodeTracker:
    """Completed environment episodes per run, in time order.

    Args:
        batch_size: the env batch shape ``[R, E]`` (runs first).
        gamma: the environment's discount for J.
    """

    def __init__(self, batch_size, gamma: float, dtype=torch.float64):
        self.R, self.E = int(batch_size[0]), int(batch_size[1]) if len(batch_size) > 1 else 1
        self.gamma, self.dtype = float(gamma), dtype
        N = self.R * self.E
        self._ret = torch.zeros(N, dtype=dtype)   # discounted return of the open episode
        self._len = torch.zeros(N, dtype=torch.long)
        self.returns = [[] for _ in range(self.R)]
        self.lengths = [[] for _ in range(self.R)]

    def counts(self) -> torch.Tensor:
        return torch.tensor([len(r) for r in self.returns])

    def update(self, batch: TensorDictBase) -> None:
        T = batch.batch_size[-1]
        r = batch.get(("next", "reward"))[..., 0].reshape(-1, T).to(self.dtype)
        done = batch.get(("next", "done"))[..., 0].reshape(-1, T)
        N = r.shape[0]
        ar = torch.arange(T).expand(N, T)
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
        runs = rows // self.E
        rets, lens = seg[rows, cols], (k[rows, cols] + 1)
        order = torch.argsort(cols * N + rows, stable=True)  # time order (ties: row order)
        for run, ret, ln in zip(runs[order].tolist(), rets[order].tolist(), lens[order].tolist()):
            self.returns[run].append(ret)
            self.lengths[run].append(ln)
        self._ret = seg[:, -1]   # the open episode at the batch end (zeroed if it just ended)
        self._len = k[:, -1] + 1
        self._ret = torch.where(done[:, -1], torch.zeros_like(self._ret), self._ret)
        self._len = torch.where(done[:, -1], torch.zeros_like(self._len), self._len)

    def summary(self, n: int) -> tuple[torch.Tensor, torch.Tensor]:
        """Per run mean J and mean L over its first ``n`` completed episodes (``[R]`` each)."""
        if int(self.counts().min()) < n:
            raise RuntimeError(f"EpisodeTracker: some run has fewer than {n} completed episodes "
                               f"({self.counts().tolist()})")
        J = torch.tensor([sum(r[:n]) / n for r in self.returns], dtype=self.dtype)
        L = torch.tensor([sum(x[:n]) / n for x in self.lengths], dtype=self.dtype)
        return J, L
