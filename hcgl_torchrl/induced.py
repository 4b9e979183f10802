"""Induced environments (thesis §4.1.3): each control block's own transitions and episodes.

From a collected ``[*B, T]`` batch (``B = [R, E]``, time last, as TorchRL collectors and
``env.rollout`` give it), a block's induced environment has one transition per *decision that starts
a transition* (a decision that does not end the block's induced episode):

* ``state`` / ``action``: the block's input and output at the decision step ``t_k``;
* ``reward``: the value on the block's reward edge at its next decision ``t_{k+1}`` (a reward
  accumulator there holds the reward of ``r_{t_k+1} .. r_{t_{k+1}}``), or, when the environment
  episode ends first, at the *terminal cycle* evaluated on that step's next state
  (:meth:`CompiledGraph.terminal_cycle`), so the last reward of an episode is never lost;
* ``next_state``: the block's input at ``t_{k+1}`` (or at the terminal cycle);
* ``local_terminal``: the block ended its induced episode at ``t_{k+1}`` (horizon or locally
  absorbing); ``terminated`` / ``truncated``: the environment episode ended (absorbing / horizon);
* ``n_steps``: environment steps between the two decision points (``gamma^N`` of SMDP targets);
* ``episode`` / ``step``: index of the block's induced episode (per environment) and of the
  transition inside it; ``policy``: the carried per-episode policy state (e.g. PGPE parameters);
  ``records``: what the policy recorded when it took the action (``records()`` policies, e.g. the
  log-probability on-policy losses need), present only for such policies.

Transitions that straddle two batches are completed with the next batch (the extractor keeps the
unfinished tail).  Complete induced episodes come with their discounted return (the block's
``gamma``) and length.  Everything is vectorised over environments and time.
"""
from __future__ import annotations

from dataclasses import dataclass

import torch
from tensordict import TensorDict, TensorDictBase

from . import keys as K

__all__ = ["InducedData", "InducedEnvironment", "extract_all"]

_BIG = 1 << 40


@dataclass
class InducedData:
    """What a learner consumes: flat ``transitions`` ``[M]`` and complete ``episodes`` ``[P]``."""

    block: str
    transitions: TensorDictBase
    episodes: TensorDictBase

    @property
    def n_episodes(self) -> int:
        return int(self.episodes.batch_size[0])


def _next_index(mask: torch.Tensor, strict: bool) -> torch.Tensor:
    """For each t, the smallest t'' >= t (or > t when ``strict``) with ``mask[..., t'']``; _BIG if none."""
    T = mask.shape[-1]
    idx = torch.where(mask, torch.arange(T, device=mask.device).expand_as(mask),
                      torch.full_like(mask, _BIG, dtype=torch.long))
    nxt = torch.flip(torch.cummin(torch.flip(idx, [-1]), -1).values, [-1])
    if strict:
        nxt = torch.cat([nxt[..., 1:], torch.full_like(nxt[..., :1], _BIG)], -1)
    return nxt


def _take(x: torch.Tensor, idx: torch.Tensor) -> torch.Tensor:
    """x [N, T, *F], idx [N, T] (clamped) -> x[n, idx[n, t]]."""
    idx = idx.clamp(max=x.shape[1] - 1)
    return torch.gather(x, 1, idx.reshape(*idx.shape, *([1] * (x.ndim - 2))).expand(*idx.shape, *x.shape[2:]))


class InducedEnvironment:
    """Stateful extractor of one control block's induced data, batch after batch."""

    def __init__(self, graph, block: str):
        self.graph, self.name = graph, block
        self.block = graph.block(block)
        if self.block.reward_key is None:
            raise ValueError(f"control block {block!r} has no reward edge, so it has no induced environment; "
                             f"connect one with g.reward(<source>, {block!r})")
        self._pending: TensorDictBase | None = None
        self._offset = 0          # global time index of the first step of the pending tail
        self._carry = None        # per-row (episode count, open length, open return)

    # ------------------------------------------------------------------ gathering
    def _fields(self, batch: TensorDictBase, terminal: TensorDictBase | None) -> TensorDictBase:
        b, nm = self.block, self.name
        f = {
            "x": batch.get(K.record_key(nm, "in")),
            "a": batch.get(K.out_key(nm)),
            "dec": batch.get(K.record_key(nm, "decision"))[..., 0],
            "end": (batch.get(K.nxt(K.alarm_key(nm)))[..., 0] if b.raises_alarm else
                    torch.zeros(batch.batch_size, dtype=torch.bool, device=batch.device)),
            "rew": batch.get(b.reward_key),
            "done": batch.get(("next", "done"))[..., 0],
            "terminated": batch.get(("next", "terminated"))[..., 0],
            "truncated": batch.get(("next", "truncated"))[..., 0],
        }
        idle = batch.get(K.WAVE_IDLE_KEY, None)        # synchronous waves: idle steps make no decision
        if idle is not None:
            f["dec"] = f["dec"] & ~idle[..., 0]
        for k, key in b.policy_state_keys().items():
            f[f"policy_{k}"] = batch.get(K.nxt(key))
        for k, key in b.record_keys().items():
            f[f"rec_{k}"] = batch.get(key)
        f["term_x"] = torch.zeros_like(f["x"])
        f["term_rew"] = torch.zeros_like(f["rew"])
        if terminal is not None:
            mask = f["done"]
            f["term_x"][mask] = terminal.get(K.record_key(nm, "in"))
            f["term_rew"][mask] = terminal.get(b.reward_key)
        return TensorDict(f, batch_size=batch.batch_size)

    def extract(self, batch: TensorDictBase, terminal: TensorDictBase | None = None) -> InducedData:
        """``terminal``: the graph's terminal cycle on ``batch["next"][done]`` (rows in ``done`` order)."""
        if batch.ndim < 2:
            raise ValueError(f"induced extraction needs a [*B, T] batch (time last), got batch_size "
                             f"{list(batch.batch_size)}")
        B, T = batch.batch_size[:-1], batch.batch_size[-1]
        data = self._fields(batch, terminal).reshape(-1, T)
        Tp = 0
        if self._pending is not None:
            Tp = self._pending.batch_size[-1]
            data = torch.cat([self._pending, data], dim=1)
        N, TT = data.batch_size
        dec, end, done = data["dec"], data["end"], data["done"]
        start = dec & ~end
        nd = _next_index(dec, strict=True)
        ndone = _next_index(done, strict=False)
        by_done = start & (ndone < nd)
        complete = start & (by_done | (nd < TT))
        stop = torch.where(by_done, ndone, nd)              # index of the closing step
        emit = complete & (stop >= Tp)
        ar = torch.arange(TT, device=dec.device).expand(N, TT)

        rew = torch.where(by_done.unsqueeze(-1), _take(data["term_rew"], ndone), _take(data["rew"], nd))
        nxt_x = torch.where(by_done.unsqueeze(-1), _take(data["term_x"], ndone), _take(data["x"], nd))
        local = ~by_done & _take(end.unsqueeze(-1), nd)[..., 0]
        term = by_done & _take(data["terminated"].unsqueeze(-1), ndone)[..., 0]
        trunc = by_done & _take(data["truncated"].unsqueeze(-1), ndone)[..., 0]
        n_steps = torch.where(by_done, ndone - ar + 1, nd - ar)
        last = by_done | local

        episodes, ep_id, k = self._episodes(emit, last, rew[..., 0], term, trunc, local, B)

        sel = emit
        rows = torch.arange(N, device=sel.device).unsqueeze(-1).expand(N, TT)[sel]
        bidx = torch.stack(torch.unravel_index(rows, tuple(B)), -1) if len(B) else rows.unsqueeze(-1)
        trans = {
            "batch_index": bidx, "run": bidx[:, 0],
            "t": (ar + self._offset)[sel],
            "state": data["x"][sel], "action": data["a"][sel], "reward": rew[sel],
            "next_state": nxt_x[sel], "local_terminal": local[sel], "terminated": term[sel],
            "truncated": trunc[sel], "last": last[sel], "n_steps": n_steps[sel],
            "episode": ep_id[sel], "step": k[sel],
        }
        pol = {k_[7:]: data[k_][sel] for k_ in data.keys() if k_.startswith("policy_")}
        if pol:
            trans["policy"] = TensorDict(pol, batch_size=[int(sel.sum())])
        rec = {k_[4:]: data[k_][sel] for k_ in data.keys() if k_.startswith("rec_")}
        if rec:
            trans["records"] = TensorDict(rec, batch_size=[int(sel.sum())])
        transitions = TensorDict(trans, batch_size=[int(sel.sum())])

        # keep the tail from the earliest unfinished transition for the next batch
        open_start = start & ~complete
        first_open = torch.where(open_start, ar, torch.full_like(ar, _BIG)).min()
        cut = int(min(first_open.item(), TT))
        self._pending = data[:, cut:].clone() if cut < TT else None
        self._offset += cut
        return InducedData(self.name, transitions, episodes)

    # ------------------------------------------------------------------ episode bookkeeping
    def _episodes(self, emit, last, rew, term, trunc, local, B):
        N, TT = emit.shape
        if self._carry is None:
            dev = rew.device
            self._carry = (torch.zeros(N, dtype=torch.long, device=dev), torch.zeros(N, dtype=torch.long, device=dev),
                           torch.zeros(N, dtype=rew.dtype, device=dev))
        count0, len0, ret0 = self._carry
        em_last = emit & last
        c_excl = torch.cumsum(emit.long(), -1) - emit.long()          # emitted steps strictly before t
        lasts_excl = torch.cumsum(em_last.long(), -1) - em_last.long()  # episode ends strictly before t
        # emitted count at the most recent episode end strictly before t
        c_at_last = torch.where(em_last, c_excl + 1, torch.zeros_like(c_excl))
        c_at_last = torch.cummax(c_at_last, -1).values
        c_at_last = torch.cat([torch.zeros_like(c_at_last[:, :1]), c_at_last[:, :-1]], -1)
        k = torch.where(lasts_excl > 0, c_excl - c_at_last, len0.unsqueeze(-1) + c_excl)
        ep_id = count0.unsqueeze(-1) + lasts_excl
        gamma = self.block.gamma
        contrib = torch.where(emit, (gamma ** k.to(rew.dtype)) * rew, torch.zeros_like(rew))
        slot = lasts_excl  # 0: the episode open at the batch start
        S = TT + 1
        ret = torch.zeros(N, S, dtype=rew.dtype, device=rew.device).scatter_add_(1, slot, contrib)
        length = torch.zeros(N, S, dtype=torch.long, device=rew.device).scatter_add_(1, slot, emit.long())
        ret[:, 0] += ret0
        length[:, 0] += len0
        n_last = em_last.sum(-1)
        done_slots = torch.arange(S, device=rew.device).unsqueeze(0) < n_last.unsqueeze(-1)
        # flags of each episode's last transition, by slot
        fl = torch.zeros(N, S, 3, dtype=torch.bool, device=rew.device)
        flags = torch.stack([term, trunc, local], -1)
        fl[em_last.nonzero(as_tuple=True)[0], lasts_excl[em_last]] = flags[em_last]
        rows = torch.arange(N, device=rew.device).unsqueeze(-1).expand(N, S)[done_slots]
        bidx = torch.stack(torch.unravel_index(rows, tuple(B)), -1) if len(B) else rows.unsqueeze(-1)
        P = int(done_slots.sum())
        episodes = TensorDict({
            "batch_index": bidx, "run": bidx[:, 0],
            "episode": (count0.unsqueeze(-1) + torch.arange(S, device=rew.device))[done_slots],
            "return": ret[done_slots], "length": length[done_slots],
            "terminated": fl[..., 0][done_slots], "truncated": fl[..., 1][done_slots],
            "local_terminal": fl[..., 2][done_slots],
        }, batch_size=[P])
        open_slot = n_last.unsqueeze(-1)
        self._carry = (count0 + n_last, length.gather(1, open_slot)[:, 0], ret.gather(1, open_slot)[:, 0])
        return episodes, ep_id, k


def extract_all(graph, extractors: dict[str, InducedEnvironment], batch: TensorDictBase) -> dict[str, InducedData]:
    """Run the terminal cycle once on the batch's done steps, then every block's extractor."""
    done = batch.get(("next", "done"))[..., 0]
    terminal = graph.terminal_cycle(batch.get("next")[done]) if bool(done.any()) else None
    return {n: ex.extract(batch, terminal) for n, ex in extractors.items()}
