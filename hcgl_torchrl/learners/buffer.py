"""Per-run buffer of induced episodes: from :class:`~hcgl_torchrl.induced.InducedData` to dense
``[R, n, T]`` batches of complete episodes.

Transitions arrive flat (``[M]``, any order, an episode's transitions possibly spread over several
batches); complete episodes arrive with their length.  An episode is *usable* when every one of its
transitions is buffered (it was not started while the learner was not observing); otherwise it is
dropped with its transitions.  When run ``r`` holds ``n`` usable episodes, its ``n`` oldest ones
(arrival order) form its slice of the batch; runs with fewer wait (``ready[r]`` is False and their
slice is zero).  Episodes beyond ``n`` stay for the next batch.

Transitions are keyed by ``(run, env, episode)`` packed into one int64: ``R < 2^16``,
``E < 2^20``, per-env episode ids ``< 2^27``.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import torch

__all__ = ["EpisodeBatch", "EpisodeBuffer"]

_RUN_BITS, _ENV_BITS, _EP_BITS = 16, 20, 27


@dataclass
class EpisodeBatch:
    """``n`` complete induced episodes per run, padded to ``T`` decisions.

    ``reward``, ``discount``, ``mask``: ``[R, n, T]`` (``discount`` is ``gamma^k`` for the k-th
    decision, or ``gamma^(env steps before it)`` with ``discount="time"``); ``fields``: the learner's
    per-transition fields, ``[R, n, T, ...]`` (zero past an episode's end); ``sums``: the fields the
    buffer was asked to sum (``EpisodeBuffer(summed=...)``), summed over each episode's decisions,
    ``[R, n, ...]`` (never padded to ``T``); ``ready [R]``: runs that have ``n`` episodes here.
    """

    ready: torch.Tensor
    reward: torch.Tensor
    discount: torch.Tensor
    mask: torch.Tensor
    length: torch.Tensor
    fields: dict = field(default_factory=dict)
    sums: dict = field(default_factory=dict)

    @property
    def returns(self) -> torch.Tensor:
        """Discounted episode returns ``[R, n]``, ``sum_k discount_k r_k``."""
        return (self.discount * self.reward).sum(-1)

    def first(self, name: str) -> torch.Tensor:
        """``fields[name]`` at each episode's first decision, ``[R, n, ...]``."""
        return self.fields[name][:, :, 0]

    @property
    def n_runs(self) -> int:
        return int(self.ready.shape[0])

    @property
    def n_episodes(self) -> int:
        return int(self.reward.shape[1])


class EpisodeBuffer:
    """See the module docstring.  ``gamma``/``discount`` set the batch's discount factors; the fields
    named in ``summed`` reach the batch only as per-episode sums (``EpisodeBatch.sums``): a learner that
    needs no more (REINFORCE's summed scores) then costs ``[R, n, ...]``, not ``[R, n, T, ...]``."""

    def __init__(self, n_runs: int, n_episodes: int, gamma: float = 1.0, discount: str = "decision",
                 summed: tuple = ()):
        if not isinstance(n_episodes, int) or n_episodes <= 0:
            raise ValueError(f"n_episodes must be a positive int, got {n_episodes!r}")
        if discount not in ("decision", "time"):
            raise ValueError(f"discount must be 'decision' (gamma^k, k-th decision) or 'time' "
                             f"(gamma^(env steps since the episode start)); got {discount!r}")
        if n_runs >= 1 << _RUN_BITS:
            raise ValueError(f"at most {1 << _RUN_BITS} runs, got {n_runs}")
        self.n_runs, self.n = n_runs, n_episodes
        self.gamma, self.discount = float(gamma), discount
        self.summed = tuple(summed)
        self.clear()

    def clear(self) -> None:
        self._tr: dict | None = None        # buffered transitions, consolidated
        self._tr_new: list[dict] = []       # arrived since: concatenated only when a batch or a drop needs them
        self._ep: dict | None = None

    def _parts(self) -> list[dict]:
        return ([self._tr] if self._tr is not None else []) + self._tr_new

    def _transitions(self) -> dict | None:
        """Every buffered transition in arrival order (one concatenation of what arrived since the last)."""
        if self._tr_new:
            parts = self._parts()
            self._tr = parts[0] if len(parts) == 1 else {k: torch.cat([p[k] for p in parts]) for k in parts[0]}
            self._tr_new = []
        return self._tr

    def drop_incomplete(self) -> None:
        """Forget transitions of episodes that have not completed (their data stopped: the graph's
        induced extractors were reset, e.g. between training and evaluation); complete episodes stay."""
        if self._transitions() is None:
            return
        if self._ep is None:
            self._tr = None
            return
        keep = torch.isin(self._tr["code"], self._ep["code"])
        self._tr = {k: v[keep] for k, v in self._tr.items()} if bool(keep.any()) else None

    @property
    def n_transitions(self) -> int:
        return sum(int(p["code"].shape[0]) for p in self._parts())

    def counts(self) -> torch.Tensor:
        """Buffered complete episodes per run ``[R]``."""
        if self._ep is None:
            return torch.zeros(self.n_runs, dtype=torch.long)   # nothing buffered yet: on the CPU
        return torch.bincount(self._ep["run"], minlength=self.n_runs)

    # ------------------------------------------------------------------ adding
    def _code(self, bidx: torch.Tensor, episode: torch.Tensor) -> torch.Tensor:
        if bidx.ndim != 2 or bidx.shape[1] != 2:
            raise ValueError(f"learners need induced data from [R, E] batches (batch_index [M, 2]); got "
                             f"batch_index of shape {list(bidx.shape)}")
        run, env = bidx[:, 0].long(), bidx[:, 1].long()
        if bool((run >= self.n_runs).any()) or bool((run < 0).any()):
            raise ValueError(f"run index {int(run.max())} out of range: the learner has {self.n_runs} runs")
        if bool((env >= 1 << _ENV_BITS).any()) or bool((episode >= 1 << _EP_BITS).any()):
            raise ValueError(f"env index or episode id too large for the episode buffer "
                             f"(E < 2^{_ENV_BITS}, episode < 2^{_EP_BITS})")
        return ((run << _ENV_BITS) | env) << _EP_BITS | episode.long()

    @staticmethod
    def _cat(old, new):
        return new if old is None else {k: torch.cat([old[k], new[k]]) for k in old}

    def add(self, data, fields: dict) -> None:
        tr, ep = data.transitions, data.episodes
        if len(tr):
            new = {"code": self._code(tr["batch_index"], tr["episode"]), "run": tr["run"].long(),
                   "step": tr["step"].long(), "reward": tr["reward"].reshape(-1).double(),
                   "n_steps": tr["n_steps"].reshape(-1).long()}
            new.update({f"f:{k}": v for k, v in fields.items()})
            self._tr_new.append(new)   # not concatenated here: that would copy the whole buffer per add
        if len(ep):
            new = {"code": self._code(ep["batch_index"], ep["episode"]), "run": ep["run"].long(),
                   "length": ep["length"].long()}
            self._ep = self._cat(self._ep, new)

    # ------------------------------------------------------------------ popping batches
    def pop(self) -> EpisodeBatch | None:
        """The next batch (removing what it uses), or ``None`` when no run has ``n`` usable episodes."""
        batches = self.pop_all(limit=1)
        return batches[0] if batches else None

    def pop_all(self, limit: int | None = None) -> list[EpisodeBatch]:
        """Every batch the buffer holds, oldest first (at most ``limit``), removed in one pass: the same
        batches as calling :meth:`pop` until it gives ``None`` -- batch ``j`` takes each run's usable
        episodes of arrival rank ``j n .. (j + 1) n - 1``, for the runs that have that many -- without
        filtering the whole buffer once per batch."""
        if self._ep is None:
            return []
        ep, R, n = self._ep, self.n_runs, self.n
        P = ep["code"].shape[0]
        codes = [p["code"] for p in self._parts()]
        dev = ep["code"].device
        tr_code = torch.cat(codes) if codes else torch.zeros(0, dtype=torch.long, device=dev)
        sorted_tr = torch.sort(tr_code).values
        count = (torch.searchsorted(sorted_tr, ep["code"], right=True)
                 - torch.searchsorted(sorted_tr, ep["code"]))
        usable = count == ep["length"]
        # rank of each usable episode inside its run, in arrival order
        bucket = torch.where(usable, ep["run"], torch.full_like(ep["run"], R))
        order = torch.argsort(bucket * P + torch.arange(P, device=dev))
        per = torch.bincount(bucket, minlength=R + 1)
        start = torch.cumsum(per, 0) - per
        rank = torch.empty_like(order)
        rank[order] = torch.arange(P, device=dev) - start[bucket[order]]
        full = per[:R] // n                                       # complete batches per run
        k = int(full.max()) if limit is None else min(int(full.max()), int(limit))
        wave = rank // n                                          # the batch an episode belongs to
        selected = usable & (wave < full.clamp(max=k)[ep["run"].clamp(max=R - 1)])
        drop = ~usable
        # transitions -> their episode
        ep_sorted, ep_order = torch.sort(ep["code"])
        pos = torch.searchsorted(ep_sorted, tr_code).clamp(max=P - 1)
        match = ep_sorted[pos] == tr_code
        tr_ep = ep_order[pos]
        tr_sel = match & selected[tr_ep]
        tr_drop = match & drop[tr_ep]
        gone = tr_sel | tr_drop
        if k or bool(gone.any()):
            self._transitions()   # the fields are needed: concatenate what arrived
        batches = []
        if k:
            # the selected transitions once, grouped by batch (a stable sort keeps their order)
            idx = tr_sel.nonzero()[:, 0]
            w = wave[tr_ep[idx]]
            w, perm = torch.sort(w, stable=True)
            idx = idx[perm]
            # the bookkeeping columns gathered; the (possibly wide) fields are read by _dense
            # straight into each batch's dense layout
            sel = {k_: v[idx] for k_, v in self._tr.items() if not k_.startswith("f:")}
            r_of = rank[tr_ep[idx]] - w * n
            bounds = torch.searchsorted(w, torch.arange(k + 1, device=dev)).tolist()
            for j in range(k):
                a, b = bounds[j], bounds[j + 1]
                batches.append(self._dense({k_: v[a:b] for k_, v in sel.items()}, r_of[a:b], full > j,
                                           self._tr, idx[a:b]))
        keep_ep = ~(selected | drop)
        self._ep = {k_: v[keep_ep] for k_, v in ep.items()} if bool(keep_ep.any()) else None
        if bool(gone.any()):
            keep_tr = ~gone
            self._tr = {k_: v[keep_tr] for k_, v in self._tr.items()} if bool(keep_tr.any()) else None
        return batches

    def _dense(self, tr: dict, rank: torch.Tensor, ready: torch.Tensor, src: dict, rows: torch.Tensor) -> EpisodeBatch:
        """``tr``: one batch's transitions (bookkeeping columns); ``rank``: each one's episode slot in
        its run; the fields are ``src["f:..."][rows]`` (``rows``: the buffer rows of ``tr``)."""
        R, n = self.n_runs, self.n
        slot = tr["run"] * n + rank
        T = int(tr["step"].max()) + 1
        flat = slot * T + tr["step"]

        def dense(v, fill=0):
            out = v.new_full((R * n * T, *v.shape[1:]), fill)
            out[flat] = v
            return out.reshape(R, n, T, *v.shape[1:])

        # a field [M, ...] -> [R, n, T, ...] in one gather of the rows it needs (each dense slot's
        # buffer row, padding zeroed): the same tensor as ``dense(src[key][rows])`` without the
        # intermediate copy of the batch's rows and the zero fill under them
        pos = torch.full((R * n * T,), -1, dtype=torch.long, device=flat.device)
        pos[flat] = rows
        pad = pos < 0

        def gathered(v):
            out = v.index_select(0, pos.clamp(min=0))
            out[pad] = 0
            return out.reshape(R, n, T, *v.shape[1:])

        mask = dense(torch.ones_like(tr["step"], dtype=torch.bool), False)
        if self.discount == "decision":
            k = torch.arange(T, dtype=torch.float64, device=slot.device).expand(R, n, T)
        else:
            ns = dense(tr["n_steps"]).double()
            k = torch.cumsum(ns, -1) - ns
        discount = torch.where(mask, self.gamma ** k, torch.zeros_like(k))
        fields, sums = {}, {}
        for k_, v in src.items():
            if k_.startswith("f:") and k_[2:] in self.summed:
                v = v[rows]
                sums[k_[2:]] = v.new_zeros(R * n, *v.shape[1:]).index_add_(0, slot, v).reshape(R, n, *v.shape[1:])
            elif k_.startswith("f:"):
                fields[k_[2:]] = gathered(v)
        return EpisodeBatch(ready=ready, reward=dense(tr["reward"]), discount=discount, mask=mask,
                            length=mask.sum(-1), fields=fields, sums=sums)
