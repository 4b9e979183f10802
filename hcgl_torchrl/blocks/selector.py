"""Selector block (thesis §4.1.3 "Selector Block").

The first data input is an integer (a float is rounded) that picks one chain of blocks; the other
inputs are concatenated into the chain input ``("hcgl", sel, "chain_in")``, read by the first block
of every chain; the selector's output is the output of the last block of the selected chain.  Each
chain ``c`` gets an ``active`` mask ``("hcgl", sel, "active", c)``: blocks of inactive chains hold
their outputs and carried state, record no decision and raise no alarm.  A chain is reset when it
becomes selected *(orig)*: ``("hcgl", sel, "enter", c)`` acts as ``is_init`` for its blocks.

The selector runs as two modules: the head (this class) before the chains and
:class:`SelectorTail` after them.
"""
from __future__ import annotations

import torch

from .. import keys as K
from .._compat import td_get, td_set
from .base import Block, Carried

__all__ = ["SelectorBlock", "SelectorTail"]


def active_key(sel: str, c: int):
    return (K.ROOT, sel, "active", str(c))


def enter_key(sel: str, c: int):
    return (K.ROOT, sel, "enter", str(c))


def chain_in_key(sel: str):
    return (K.ROOT, sel, "chain_in")


class SelectorBlock(Block):
    """Args: ``chains``: list of chains, each a list of names of blocks added to the same graph."""

    kind = "selector"

    def __init__(self, chains: list[list[str]]):
        super().__init__()
        if not chains or any(not isinstance(c, (list, tuple)) or not c for c in chains):
            raise ValueError("SelectorBlock: chains must be a non-empty list of non-empty lists of block names")
        self.chains = [list(c) for c in chains]
        self.tail: SelectorTail | None = None

    def carried(self):
        return {"index": Carried((1,), torch.int64, -1)}

    def wire(self, *args, **kwargs):
        super().wire(*args, **kwargs)
        self.out_keys = [k for k in self.out_keys if k != K.out_key(self.name)]  # the tail writes it

    def extra_out_keys(self):
        n = len(self.chains)
        return ([chain_in_key(self.name)] + [active_key(self.name, c) for c in range(n)]
                + [enter_key(self.name, c) for c in range(n)])

    def forward(self, td):
        first = td_get(td, self.input_keys[0])
        rest = self.input_keys[1:]
        idx = (first.round() if first.is_floating_point() else first).long().clamp(0, len(self.chains) - 1)
        idx = idx[..., :1]
        prev = td_get(td, self.carried_key("index"))
        if self._terminal(td):
            idx = prev.clamp(min=0)
        init = td_get(td, K.IS_INIT_KEY)
        if rest:
            td_set(td, chain_in_key(self.name), torch.cat([td_get(td, k) for k in rest], -1) if len(rest) > 1
                   else td_get(td, rest[0]))
        for c in range(len(self.chains)):
            act = idx == c
            td_set(td, active_key(self.name, c), act)
            td_set(td, enter_key(self.name, c), act & ((prev != c) | init))
        td_set(td, K.nxt(self.carried_key("index")), idx)
        return td


class SelectorTail(Block):
    """Gathers the output of the last block of the selected chain."""

    kind = "selector_tail"

    def __init__(self, head: SelectorBlock):
        super().__init__()
        self.head_name = None
        self._n = len(head.chains)

    def forward(self, td):
        outs = [td_get(td, k) for k in self.input_keys]
        sel = self.head_name
        out = outs[0]
        for c in range(1, self._n):
            out = torch.where(td_get(td, active_key(sel, c)), outs[c], out)
        td_set(td, K.out_key(sel), out)
        return td
