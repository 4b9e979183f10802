"""Block-level demonstrations: one control block's induced episodes (thesis §4.1.3) read back from
a run's saved transitions (the ``transitions/`` folder, :mod:`.transitions`).

What ``train.py`` saves per control block ``b`` and environment step (keys of :mod:`hcgl_torchrl.keys`):
``("hcgl", b, "in")`` (the block's input), ``("hcgl", b, "out")`` (its output, held between
decisions), ``("hcgl", b, "decision")`` (its gate was open), ``("next", "hcgl", b, "alarm")`` (it
ended its induced episode there; only for a block that raises alarms) and
``("next", "hcgl", b, "in")``: the block's input at the start of the following cycle -- the next
step's ``("hcgl", b, "in")``, or, on a step that ends the environment episode, the input evaluated
on that step's next state by the graph's terminal cycle (:func:`add_next_inputs`; the terminal
cycle's value too on the last saved step, whose next cycle was never run: no transition is closed
there, see below).

:func:`block_episodes` cuts those steps the way :mod:`hcgl_torchrl.induced` cuts a learner's data:
one transition per decision that does not end the block's episode, with the state and action at the
decision and the *next state* at the block's next decision (or at the terminal cycle when the
environment episode ends first); an induced episode ends at the block's own alarm (its horizon or
absorbing state) or at the end of the environment episode.  Episodes cut off by the end of the data
(and a stream's first episode when its first row is not an episode start, ``t > 0``) are dropped
and counted.  Vectorised: no Python loop over rows, transitions or episodes.
"""
from __future__ import annotations

from dataclasses import dataclass

import torch
from tensordict import TensorDict, TensorDictBase

from .. import keys as K

__all__ = ["BlockEpisodes", "BlockSelectionError", "add_next_inputs", "block_episodes", "saved_blocks"]

_BIG = 1 << 62


class BlockSelectionError(ValueError):
    """Saved transitions that do not hold what a block's induced episodes need."""


@dataclass
class BlockEpisodes:
    """Block ``block``'s complete induced episodes: ``steps`` ``[P, T]`` (``state``, ``action``,
    ``next_state``, ``mask``; padded at the end with zeros, ``mask`` False) and ``episodes`` ``[P]``
    (``run``, ``env``, ``t`` (environment step of the first decision), ``length`` (transitions),
    ``local_terminal`` (ended by the block's alarm), ``terminated`` / ``truncated`` (ended with the
    environment episode)); ``n_dropped``: episodes left out because the data cuts them."""

    block: str
    steps: TensorDictBase
    episodes: TensorDictBase
    n_dropped: int = 0


# ---------------------------------------------------------------------- what train.py saves
def add_next_inputs(graph, batches: list) -> list:
    """Batches ``[R, E, T_k]`` consecutive in time (one evaluation phase) with
    ``("next", "hcgl", b, "in")`` set for every control block ``b`` of ``graph`` (see the module
    docstring); returns them as one ``[R, E, sum T_k]`` batch in a list.  The terminal cycle runs once,
    on the done steps and the last step only."""
    if not batches:
        return []
    data = torch.cat(list(batches), dim=-1)
    ends = data.get(("next", "done"))[..., 0].clone()
    ends[..., -1] = True                  # the last saved step: its next cycle was never run
    term = graph.terminal_cycle(data.get("next")[ends])
    for name in graph.control_blocks():
        x = data.get(K.record_key(name, "in"))
        nxt = torch.cat([x[..., 1:, :], x[..., -1:, :]], dim=-2)
        nxt[ends] = term.get(K.record_key(name, "in")).to(nxt.dtype)
        data.set(K.nxt(K.record_key(name, "in")), nxt)
    return [data]


def saved_blocks(td: TensorDictBase) -> dict[str, bool]:
    """``{block: whether its alarm was saved}`` for every block with a saved input ``("hcgl", b, "in")``."""
    if K.ROOT not in td.keys():
        return {}
    root = td.get(K.ROOT)
    names = [n for n in root.keys() if isinstance(root.get(n), TensorDictBase) and "in" in root.get(n).keys()]
    return {n: K.nxt(K.alarm_key(n)) in td.keys(include_nested=True) for n in sorted(names)}


# ---------------------------------------------------------------------- selection
def _next_index(mask: torch.Tensor, group: torch.Tensor, strict: bool) -> torch.Tensor:
    """For each row i, the smallest j >= i (> i when ``strict``) in the same group with ``mask[j]``;
    ``_BIG`` where there is none (rows sorted by group, each group contiguous)."""
    M = mask.shape[0]
    idx = torch.where(mask, torch.arange(M), torch.full((M,), _BIG, dtype=torch.long))
    nxt = torch.flip(torch.cummin(torch.flip(idx, [0]), 0).values, [0])
    if strict:
        nxt = torch.cat([nxt[1:], torch.full((1,), _BIG, dtype=torch.long)])
    same = group[nxt.clamp(max=M - 1)] == group
    return torch.where((nxt < _BIG) & same, nxt, torch.full_like(nxt, _BIG))


def block_episodes(td: TensorDictBase, block: str) -> BlockEpisodes:
    """Block ``block``'s complete induced episodes from saved transitions ``td`` (flat ``[M]`` as the
    ``transitions/`` folder holds them, or ``[R, E, T]`` steps): see the module docstring.  Rows are
    grouped by ``(run, env)`` in their stored (time) order.  Raises :class:`BlockSelectionError`
    naming the blocks present when ``block`` is not, and the missing key when a block's alarm or next
    input was not saved."""
    if not isinstance(td, TensorDictBase) or td.batch_dims < 1 or td.numel() == 0:
        raise BlockSelectionError(f"block_episodes: expected saved transitions (a non-empty TensorDict), got "
                                  f"{getattr(td, 'batch_size', type(td).__name__)}")
    flat = td.reshape(-1) if td.batch_dims != 1 else td
    if td.batch_dims > 1 and "run" not in flat.keys():      # [*B, T] steps: one stream per leading index
        B, T = td.batch_size[:-1], td.batch_size[-1]
        R = B[0] if len(B) > 1 else 1
        stream = torch.arange(B.numel()).view(*B, 1, 1).expand(*B, T, 1).reshape(-1, 1)
        flat = flat.clone(False)
        flat.set("run", stream // (B.numel() // R))
        flat.set("env", stream % (B.numel() // R))
    blocks = saved_blocks(flat)
    if block not in blocks:
        raise BlockSelectionError(f"block {block!r} has no saved steps (no key {K.record_key(block, 'in')}); the "
                                  f"saved blocks are {sorted(blocks) or 'none'}: pass one of them (--block NAME)")
    alarmed = sorted(n for n, a in blocks.items() if a)
    need = {"its alarm": K.nxt(K.alarm_key(block)), "its output": K.out_key(block),
            "its gate": K.record_key(block, "decision"), "its next input": K.nxt(K.record_key(block, "in")),
            "the done flag": ("next", "done")}
    have = flat.keys(include_nested=True)
    for what, key in need.items():
        if key not in have:
            hint = (f"block {block!r} raises no alarm, so its induced episodes are the environment's; the blocks "
                    f"with saved alarms are {alarmed or 'none'}" if what == "its alarm" else
                    "the run was saved before train.py recorded it; run train.py again (trainer.save_transitions=true)")
            raise BlockSelectionError(f"block {block!r}: {what} {key} is not in the saved transitions; {hint}")
    M = flat.batch_size[0]
    col = lambda k: flat.get(k).reshape(M, -1)  # noqa: E731
    ids = lambda k: col(k)[:, 0].to(torch.long) if k in have else torch.zeros(M, dtype=torch.long)  # noqa: E731
    run, env = ids("run"), ids("env")
    group = run * (int(env.max()) + 1) + (env - int(env.min()))
    order = torch.sort(group, stable=True).indices
    group, run, env = group[order], run[order], env[order]
    x, a, x_next = (col(k)[order] for k in (K.record_key(block, "in"), K.out_key(block),
                                            K.nxt(K.record_key(block, "in"))))
    dec, end, done = (col(k)[order, 0].to(torch.bool) for k in (K.record_key(block, "decision"),
                                                                K.nxt(K.alarm_key(block)), ("next", "done")))
    if K.WAVE_IDLE_KEY in have:                      # synchronous waves: idle steps make no decision
        dec = dec & ~col(K.WAVE_IDLE_KEY)[order, 0].to(torch.bool)
    flag = lambda k: col(k)[order, 0].to(torch.bool) if k in have else done  # noqa: E731
    terminated, truncated = flag(("next", "terminated")), flag(("next", "truncated"))
    t = ids("t")[order] if "t" in have else None

    # transitions: each decision that does not end the episode, closed by the next decision or by done
    start = dec & ~end
    nd = _next_index(dec, group, strict=True)
    ndone = _next_index(done, group, strict=False)
    by_done = start & (ndone < nd)
    complete = start & (by_done | (nd < _BIG))
    nd_c, ndone_c = nd.clamp(max=M - 1), ndone.clamp(max=M - 1)
    next_state = torch.where(by_done.unsqueeze(-1), x_next[ndone_c], x[nd_c])
    local = complete & ~by_done & end[nd_c]
    last = complete & (by_done | local)

    # induced episodes over the transitions (in stream order)
    tr = start.nonzero()[:, 0]
    if tr.numel() == 0:
        raise BlockSelectionError(f"block {block!r}: no decision that starts a transition among {M} saved steps")
    g = group[tr]
    new = torch.ones_like(g, dtype=torch.bool)
    new[1:] = last[tr[:-1]] | (g[1:] != g[:-1])
    ep = torch.cumsum(new.long(), 0) - 1
    P0 = int(ep[-1]) + 1
    first = new.nonzero()[:, 0]
    length = torch.bincount(ep, minlength=P0)
    final = tr[first + length - 1]
    ok = last[final]
    if t is not None:   # a stream whose first row is not an episode start (t > 0): its first episode is cut
        ep_first_tr = tr[first]
        stream_start = torch.searchsorted(group.contiguous(), group[ep_first_tr])     # first row of the stream
        first_of_stream = torch.ones(P0, dtype=torch.bool)
        first_of_stream[1:] = g[first[1:]] != g[first[:-1]]
        ok &= ~(first_of_stream & (t[stream_start] > 0))
    keep = ok[ep]
    new_id = torch.cumsum(ok.long(), 0) - 1
    P = int(ok.sum())
    if P == 0:
        raise BlockSelectionError(f"block {block!r}: no complete induced episode among {M} saved steps ({P0} cut by "
                                  f"the end of the data); save whole evaluation episodes")
    Tm = int(length[ok].max())
    rows, pos = new_id[ep][keep], (torch.arange(tr.numel()) - first[ep])[keep]
    sel = tr[keep]

    def dense(v):
        out = torch.zeros(P, Tm, v.shape[-1], dtype=v.dtype)
        out[rows, pos] = v[sel]
        return out

    mask = torch.zeros(P, Tm, dtype=torch.bool)
    mask[rows, pos] = True
    steps = TensorDict({"state": dense(x), "action": dense(a), "next_state": dense(next_state), "mask": mask},
                       batch_size=[P, Tm])
    fin = final[ok]
    episodes = TensorDict({"run": run[tr[first[ok]]], "env": env[tr[first[ok]]],
                           "t": (t if t is not None else torch.zeros(M, dtype=torch.long))[tr[first[ok]]],
                           "length": length[ok], "local_terminal": local[fin],
                           "terminated": by_done[fin] & terminated[ndone_c[fin]],
                           "truncated": by_done[fin] & truncated[ndone_c[fin]]}, batch_size=[P])
    return BlockEpisodes(block, steps, episodes, n_dropped=P0 - P)
