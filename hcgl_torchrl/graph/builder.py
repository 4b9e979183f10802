"""``ControlGraph``: the builder of a control graph G = (E, B, D, C, A) (thesis §4.1.1, eq. 4.1).

Add named blocks, connect them with data, reward and alarm edges (from blocks or from the three
environment interfaces ``STATE``, ``ACTION`` (the last applied action) and ``REWARD`` (the last
reward)), then :meth:`compile` validates the graph and returns the graph-aware
``TensorDictSequential`` (:class:`~hcgl_torchrl.graph.compiled.CompiledGraph`) that runs one control
cycle in topological order::

    g = ControlGraph()
    g.add("C_H", ControlBlock(high_policy, learner=gpomdp))
    g.add("phi", FunctionBlock(errors, split_inputs=True))
    g.add("C_L", ControlBlock(low_policy, learner=pgpe, horizon=100, absorbing=close))
    g.data(STATE, "phi").data("C_H", "phi").data("phi", "C_L").data("C_L", ACTION)
    g.alarm("C_L", "C_H")
    policy = g.compile(env=env)

Validation (each a :class:`~hcgl_torchrl.graph.errors.GraphError` naming block, edge and fix):
duplicate names, edges to or from unknown blocks, unconnected inputs, shapes that do not agree,
nothing driving the action interface, cycles (edges into the action interface and alarm edges, which
are read one cycle later, do not count).
"""
from __future__ import annotations

import copy
from dataclasses import dataclass

import torch

from .. import keys as K
from ..blocks.base import Block
from ..blocks.control import ControlBlock
from ..blocks.selector import SelectorBlock, SelectorTail, active_key, chain_in_key, enter_key
from .errors import (CycleError, DuplicateBlockError, EdgeError, NoActionDriverError, ShapeMismatchError,
                     UnconnectedInputError, UnknownBlockError, alarm_reader_message, cycle_message)
from .isolation import wired_copies
from .observation import EnvKey, check_env_key_edges, env_layout, non_vector_out_dim

__all__ = ["ControlGraph", "Edge", "STATE", "ACTION", "REWARD"]

STATE, ACTION, REWARD = K.STATE, K.ACTION, K.REWARD
KINDS = ("data", "reward", "alarm")


def _env_keys_as_state(inputs, rewards):
    """``inputs`` / ``rewards`` with ``EnvKey`` sources read as the state interface (for ordering)."""
    st = lambda s: STATE if isinstance(s, EnvKey) else s  # noqa: E731
    return {n: [st(s) for s in v] for n, v in inputs.items()}, {n: st(s) for n, s in rewards.items()}


@dataclass(frozen=True)
class Edge:
    kind: str
    src: str
    dst: str

    def __str__(self):
        return f"{self.kind} edge {self.src!r} -> {self.dst!r}"


class ControlGraph:
    """Builder of named blocks and edges; see the module docstring."""

    def __init__(self):
        self.blocks: dict[str, Block] = {}
        self.edges: list[Edge] = []

    # ------------------------------------------------------------------ building
    def add(self, name: str, block: Block) -> "ControlGraph":
        if not isinstance(name, str) or not name or "/" in name:
            raise ValueError(f"block name must be a non-empty string without '/', got {name!r}")
        if name in K.INTERFACES or name == "env":
            raise DuplicateBlockError(f"block name {name!r} is reserved for an environment interface; rename the block")
        if name in self.blocks:
            raise DuplicateBlockError(
                f"a block named {name!r} already exists ({type(self.blocks[name]).__name__}); block names "
                f"must be unique: rename the new {type(block).__name__}")
        if not isinstance(block, Block):
            raise TypeError(f"block {name!r} must be a Block (FunctionBlock, ControlBlock, ...), got "
                            f"{type(block).__name__}; wrap a callable in FunctionBlock(fn)")
        self.blocks[name] = block
        return self

    def connect(self, src: str, dst: str, kind: str = "data") -> "ControlGraph":
        if kind not in KINDS:
            raise ValueError(f"edge kind must be one of {KINDS}, got {kind!r}")
        self.edges.append(Edge(kind, src, dst))
        return self

    def data(self, src: str, dst: str) -> "ControlGraph":
        return self.connect(src, dst, "data")

    def reward(self, src: str, dst: str) -> "ControlGraph":
        return self.connect(src, dst, "reward")

    def alarm(self, src: str, dst: str) -> "ControlGraph":
        return self.connect(src, dst, "alarm")

    # ------------------------------------------------------------------ compile
    def compile(self, env=None, *, runs: int | None = None, state_dim: int | None = None,
                action_dim: int | None = None, dtype: torch.dtype | None = None, observation_key="observation"):
        """Validate, order and wire the graph; return a :class:`CompiledGraph`.

        ``env`` is first mapped onto ``[R, E]`` by the one rule of :mod:`~hcgl_torchrl.graph.runs`
        (``[R, E]`` as is, ``[E]`` -> ``[1, E]`` or ``[runs, E // runs]``, ``[]`` -> ``[1, 1]``);
        the result keeps ``runs`` (R) and ``env_batch`` (the mapped ``[R, E]``), and its
        :meth:`~CompiledGraph.wrap_env` applies the same mapping.  Sizes of the interfaces come from
        ``env`` (the ``observation_key`` entries and the action spec) or from ``state_dim`` /
        ``action_dim``; ``dtype`` defaults to the env's float dtype.  ``observation_key`` is a key, a
        nested tuple key, or a list of keys whose entries are concatenated in list order, trailing
        dims flattened (:mod:`~hcgl_torchrl.graph.observation`); ``EnvKey(key)`` sources read an
        entry with its own trailing shape.

        The blocks given to :meth:`add` are not modified: the result holds wired shallow copies
        (``result.block(name)``) that share the policy, learner, ``fn`` and parameters with them, so
        one block may sit in several graphs, and one graph may be compiled again for another env.
        """
        from .compiled import CompiledGraph

        g = copy.copy(self)      # wire per-compile copies: the blocks given stay untouched (graph/isolation.py)
        g.blocks, g.edges = wired_copies(self.blocks), list(self.edges)
        check_env_key_edges(g.edges)
        lay = env_layout(env, runs, observation_key, g.edges, state_dim, action_dim, dtype)
        g._check_runs(lay.runs)
        g._as_state_view()._check_endpoints()
        chain_of = g._check_selectors()
        inputs, rewards, alarms = g._collect_edges(chain_of)
        g._check_connected(inputs, rewards)
        order = g._topological_order(*_env_keys_as_state(inputs, rewards), chain_of)
        dims = g._infer_shapes(order, inputs, rewards, lay.state_dim, lay.action_dim, lay.dtype, lay.env_shapes)
        modules = g._wire(order, inputs, rewards, alarms, chain_of, lay.state_key)
        drivers = [e.src for e in g.edges if e.kind == "data" and e.dst == ACTION]
        return CompiledGraph(modules, graph=g, order=[n for n in order], dims=dims, drivers=drivers,
                             dtype=lay.dtype, state_dim=lay.state_dim, action_dim=lay.action_dim,
                             observation_key=observation_key, state_key=lay.state_key,
                             state_interface=lay.state_interface, runs=lay.runs, env_batch=lay.env_batch)

    def _as_state_view(self) -> "ControlGraph":
        """A shallow copy whose ``EnvKey`` sources read as the state interface (both are env entries),
        for the checks written for the three interfaces."""
        view = copy.copy(self)
        view.edges = [Edge(e.kind, STATE, e.dst) if isinstance(e.src, EnvKey) else e for e in self.edges]
        return view

    # ------------------------------------------------------------------ validation steps
    def _check_runs(self, runs):
        """Policies and learners built for ``n_runs`` runs must meet an env mapped to as many."""
        for n, b in self.blocks.items():
            for what in ("policy", "learner"):
                R = getattr(getattr(b, what, None), "n_runs", None)
                if runs is not None and isinstance(R, int) and R != runs:
                    raise ShapeMismatchError(
                        f"block {n!r}: its {what} {type(getattr(b, what)).__name__} has n_runs={R}, but the env maps "
                        f"to {runs} run(s); pass compile(env=env, runs={R}) (the env then needs {R} x E sub-envs) "
                        f"or build the {what} with n_runs={runs}")

    def _check_endpoints(self):
        known = set(self.blocks) | set(K.INTERFACES)
        for e in self.edges:
            for end, what in ((e.src, "source"), (e.dst, "destination")):
                if end not in known:
                    raise UnknownBlockError(
                        f"{e}: the {what} {end!r} is not a block of this graph (blocks: "
                        f"{sorted(self.blocks)}; interfaces: {list(K.INTERFACES)}); add it with "
                        f"g.add({end!r}, ...) or fix the edge")
            if e.dst in (STATE, REWARD):
                raise EdgeError(f"{e}: the {e.dst!r} interface is written by the environment only; "
                                f"connect the block to another block or to {ACTION!r}")
            if e.dst == ACTION and e.kind != "data":
                raise EdgeError(f"{e}: only data edges may enter the action interface")
            if e.kind == "alarm":
                src = self.blocks.get(e.src)
                if src is None or not src.raises_alarm:
                    raise EdgeError(f"{e}: {e.src!r} raises no alarm; alarms come from a ControlBlock with a "
                                    f"horizon or an absorbing predicate (the end of its induced episode) or from a "
                                    f"FunctionBlock(fn, alarm=predicate) (an event on its inputs)")
                if e.dst in self.blocks and not self.blocks[e.dst].accepts_alarms:
                    raise EdgeError(alarm_reader_message(e, type(self.blocks[e.dst]).__name__))
            if e.kind == "reward":
                if not isinstance(self.blocks.get(e.dst), ControlBlock):
                    raise EdgeError(f"{e}: only control blocks take a reward; use a data edge into "
                                    f"{e.dst!r} instead")
                if e.src == ACTION:
                    raise EdgeError(f"{e}: the action interface is no reward; compute one with a FunctionBlock")

    def _check_selectors(self) -> dict[str, tuple[str, int, int]]:
        """Map chain block name -> (selector, chain index, position)."""
        chain_of = {}
        for sname, sel in self.blocks.items():
            if not isinstance(sel, SelectorBlock):
                continue
            for c, chain in enumerate(sel.chains):
                for i, b in enumerate(chain):
                    if b not in self.blocks:
                        raise UnknownBlockError(f"selector {sname!r} chain {c} names {b!r}, which is not a block "
                                                f"of this graph; add it with g.add({b!r}, ...)")
                    if isinstance(self.blocks[b], SelectorBlock):
                        raise EdgeError(f"selector {sname!r} chain {c}: nested selector {b!r} is not supported")
                    if b in chain_of:
                        raise EdgeError(f"block {b!r} is in two selector chains ({chain_of[b][0]!r} and {sname!r}); "
                                        f"each block belongs to at most one chain")
                    chain_of[b] = (sname, c, i)
        for e in self.edges:
            if e.kind == "data" and e.dst in chain_of:
                s, c, _ = chain_of[e.dst]
                raise EdgeError(f"{e}: {e.dst!r} sits in chain {c} of selector {s!r}, whose blocks take data only "
                                f"from the selector; connect {e.src!r} to the selector {s!r} instead")
        return chain_of

    def _collect_edges(self, chain_of):
        inputs = {n: [] for n in self.blocks}
        rewards, alarms = {}, {n: [] for n in self.blocks}
        for e in self.edges:
            if e.dst == ACTION:
                continue
            if e.kind == "data":
                inputs[e.dst].append(e.src)
            elif e.kind == "reward":
                if e.dst in rewards:
                    raise EdgeError(f"{e}: {e.dst!r} already takes its reward from {rewards[e.dst]!r}; a control "
                                    f"block has one reward edge (sum rewards in a FunctionBlock first)")
                rewards[e.dst] = e.src
            else:
                alarms[e.dst].append(e.src)
        for b, (s, c, i) in chain_of.items():
            chain = self.blocks[s].chains[c]
            inputs[b] = [("chain_in", s)] if i == 0 else [chain[i - 1]]
        return inputs, rewards, alarms

    def _check_connected(self, inputs, rewards):
        for n, b in self.blocks.items():
            if not b.accepts_inputs:
                if inputs[n]:
                    raise EdgeError(f"block {n!r} ({type(b).__name__}) takes no input, but has data edges from "
                                    f"{inputs[n]}")
                continue
            if not inputs[n]:
                raise UnconnectedInputError(
                    f"block {n!r} ({type(b).__name__}) has no data input; connect one with "
                    f"g.data(<source>, {n!r}) (a source is a block or one of {list(K.INTERFACES)})")
            if isinstance(b, ControlBlock) and b.learner is not None and n not in rewards:
                raise UnconnectedInputError(
                    f"control block {n!r} has a learner but no reward edge; connect one with "
                    f"g.reward(<source>, {n!r}) (e.g. from {REWARD!r} or a reward accumulator)")
            if isinstance(b, SelectorBlock) and len(inputs[n]) < 1:
                raise UnconnectedInputError(f"selector {n!r} needs its first data input: the chain index")
        if not any(e.kind == "data" and e.dst == ACTION for e in self.edges):
            raise NoActionDriverError(
                f"nothing drives the action interface; connect the block that outputs the action with "
                f"g.data(<block>, {ACTION!r}) (blocks: {sorted(self.blocks)})")

    def _deps(self, inputs, rewards, chain_of) -> dict[str, list[str]]:
        """Node -> the nodes it must run after.  Selectors split into ``name`` (head) and ``name/tail``."""
        def node(src):
            if isinstance(src, tuple):  # ("chain_in", selector)
                return src[1]
            if src in K.INTERFACES or self.blocks[src].delays:  # a delay's output is last cycle's
                return None
            return f"{src}/tail" if isinstance(self.blocks[src], SelectorBlock) else src

        deps = {}
        for n in self.blocks:
            d = [node(s) for s in inputs[n]]
            if n in rewards:
                d.append(node(rewards[n]))
            deps[n] = [x for x in d if x is not None]
            if isinstance(self.blocks[n], SelectorBlock):
                deps[f"{n}/tail"] = [c[-1] for c in self.blocks[n].chains]
        return deps

    def _topological_order(self, inputs, rewards, chain_of) -> list[str]:
        deps = self._deps(inputs, rewards, chain_of)
        order, state = [], {}

        def visit(n, path):
            if state.get(n) == "done":
                return
            if state.get(n) == "active":
                cyc = (path[path.index(n):] + [n])[::-1]  # in data-flow direction
                names = [c[: -len("/tail")] if c.endswith("/tail") else c for c in cyc]
                raise CycleError(cycle_message(names, any(isinstance(self.blocks.get(c), ControlBlock)
                                                          for c in names)))
            state[n] = "active"
            for d in deps[n]:
                visit(d, path + [n])
            state[n] = "done"
            order.append(n)

        for n in deps:  # insertion order: ties keep the order blocks were added
            visit(n, [])
        return order

    def _infer_shapes(self, order, inputs, rewards, state_dim, action_dim, dtype, env_shapes=None) -> dict:
        """Output size of every block (an int); ``EnvKey`` sources keep their trailing shape (an int
        for a vector entry, a tuple otherwise), which only a ``FunctionBlock`` may take."""
        dims = {STATE: state_dim, REWARD: 1, **(env_shapes or {})}
        if action_dim is not None:
            dims[ACTION] = action_dim

        def dim_of(src, consumer):
            if isinstance(src, tuple):
                return dims[f"{src[1]}/chain_in"]
            if src not in dims and src in self.blocks:   # a delay read before it runs (it closes a loop)
                if self.blocks[src].out_dim is None:
                    raise ShapeMismatchError(f"block {consumer!r} reads the delay block {src!r} before its input "
                                             f"size is known (it closes a loop); declare it: DelayBlock(in_dim=...)")
                return self.blocks[src].out_dim
            if src not in dims:
                raise ShapeMismatchError(f"block {consumer!r} reads the {src!r} interface, whose size is unknown; "
                                         f"pass env=... or action_dim=... to compile")
            return dims[src]

        for n in order:
            if n.endswith("/tail"):
                sname = n[: -len("/tail")]
                last = [c[-1] for c in self.blocks[sname].chains]
                ds = {b: dims[b] for b in last}
                if len(set(ds.values())) != 1:
                    raise ShapeMismatchError(f"selector {sname!r}: the last blocks of its chains output different "
                                             f"sizes {ds}; every chain must output the same size")
                dims[sname] = next(iter(ds.values()))
                continue
            b = self.blocks[n]
            in_dims = [dim_of(s, n) for s in inputs[n]]
            if any(isinstance(d, tuple) for d in in_dims):
                dims[n] = non_vector_out_dim(n, b, inputs[n], in_dims, dtype)
                continue
            if n in rewards and dim_of(rewards[n], n) != 1:
                raise ShapeMismatchError(f"reward edge {rewards[n]!r} -> {n!r}: a reward must have size 1, "
                                         f"got {dim_of(rewards[n], n)}")
            if isinstance(b, SelectorBlock):
                if in_dims[0] != 1:
                    raise ShapeMismatchError(f"selector {n!r}: its first input (from {inputs[n][0]!r}) is the chain "
                                             f"index and must have size 1, got {in_dims[0]}")
                dims[f"{n}/chain_in"] = sum(in_dims[1:])
                continue
            if not b.accepts_inputs:
                if b.out_dim is None:
                    raise ShapeMismatchError(f"block {n!r} ({type(b).__name__}) takes no input, so it must declare "
                                             f"its out_dim")
                dims[n] = b.out_dim
                continue
            total = sum(in_dims)
            if b.in_dim is not None and b.in_dim != total:
                parts = ", ".join(f"{s if not isinstance(s, tuple) else s[1] + '.chain_in'} ({d})"
                                  for s, d in zip(inputs[n], in_dims))
                raise ShapeMismatchError(f"block {n!r} expects an input of size {b.in_dim}, but its data edges give "
                                         f"{total}: {parts}; fix the edges or the block's in_dim")
            if b.out_dim is None:
                try:
                    b.out_dim = b.dry_run_out_dim(in_dims, dtype)
                except Exception as err:  # noqa: BLE001 - report which block failed and why
                    raise ShapeMismatchError(f"block {n!r} failed on an input of size {total} ({err}); check its "
                                             f"data edges or declare in_dim/out_dim") from err
            dims[n] = b.out_dim
        drivers = [e.src for e in self.edges if e.kind == "data" and e.dst == ACTION]
        for d in drivers:
            if isinstance(dims[d], tuple):
                raise ShapeMismatchError(f"data edge {d!r} -> {ACTION!r}: the action is a vector, but {d!r} has "
                                         f"shape {list(dims[d])} per env; reshape it in a FunctionBlock first")
        total = sum(dims[d] for d in drivers)
        if action_dim is not None and total != action_dim:
            parts = ", ".join(f"{d} ({dims[d]})" for d in drivers)
            raise ShapeMismatchError(f"the action interface expects size {action_dim}, but its data edges give "
                                     f"{total}: {parts}")
        return dims

    def _wire(self, order, inputs, rewards, alarms, chain_of, observation_key):
        """``observation_key``: the key the state interface is read from."""
        def key(src):
            if isinstance(src, tuple):
                return chain_in_key(src[1])
            if isinstance(src, EnvKey):
                return src.key
            if src in self.blocks and self.blocks[src].delays:
                return self.blocks[src].output_key(src)
            return {STATE: observation_key, REWARD: K.LAST_REWARD_KEY, ACTION: K.LAST_ACTION_KEY}.get(
                src, K.out_key(src))

        modules = []
        for n in order:
            if n.endswith("/tail"):
                sname = n[: -len("/tail")]
                head = self.blocks[sname]
                tail = SelectorTail(head)
                tail.head_name = sname
                tail.wire(f"{sname}", [K.out_key(c[-1]) for c in head.chains], [], None)
                tail.out_keys = [K.out_key(sname)]
                head.tail = tail
                modules.append((n, tail))
                continue
            b = self.blocks[n]
            act = ent = None
            if n in chain_of:
                s, c, _ = chain_of[n]
                act, ent = active_key(s, c), enter_key(s, c)
            b.wire(n, [key(s) for s in inputs[n]], [K.alarm_key(a) for a in alarms[n]],
                   key(rewards[n]) if n in rewards else None, act, ent)
            modules.append((n, b))
        return modules

