"""The compiled control graph: a graph-aware ``TensorDictSequential`` running one control cycle.

Its modules are the blocks in topological order (after the
:class:`~hcgl_torchrl.graph.observation.StateInterface` when the state is assembled from several env
entries) followed by the action interface, so it is the
policy of ``env.rollout`` and of a ``torchrl.collectors.Collector`` over ``graph.wrap_env(env)``.
``forward`` calls the blocks directly on the same tensordict (no sub-selection): the per-module cost
of ``TensorDictSequential``'s generic path is what dominates small graphs on CPU.  An exception
inside a block is re-raised as a ``RuntimeError`` naming the block (:mod:`~hcgl_torchrl.graph.isolation`).
"""
from __future__ import annotations

import weakref
from contextlib import contextmanager

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase, TensorDictSequential
from torchrl.envs import TransformedEnv

from .. import keys as K
from .._compat import td_get, td_set
from ..blocks.base import Block
from ..blocks.control import ControlBlock
from .isolation import block_error
from .transforms import GraphEnvTransform, make_graph_transforms, make_primer_from_specs

__all__ = ["CompiledGraph", "ActionInterface"]


class ActionInterface(TensorDictModuleBase):
    """Writes the concatenated outputs of its drivers to ``action`` and carries them as the last
    applied action ``("next", "hcgl", "env", "action")``."""

    def __init__(self, driver_keys, action_key="action"):
        super().__init__()
        self.driver_keys = list(driver_keys)
        self.in_keys = list(driver_keys)
        self.out_keys = [action_key, K.nxt(K.LAST_ACTION_KEY)]
        self.action_key = action_key

    def forward(self, tensordict):
        ks = self.driver_keys
        a = td_get(tensordict, ks[0]) if len(ks) == 1 else torch.cat([td_get(tensordict, k) for k in ks], -1)
        td_set(tensordict, self.action_key, a)
        td_set(tensordict, K.nxt(K.LAST_ACTION_KEY), a)
        return tensordict


def _driver_key(d, state_key):
    """The key a driver of the action interface writes: a block's output, an interface, an env entry."""
    from .observation import EnvKey

    if isinstance(d, EnvKey):
        return d.key
    return {K.STATE: state_key, K.REWARD: K.LAST_REWARD_KEY, K.ACTION: K.LAST_ACTION_KEY}.get(d, K.out_key(d))


class CompiledGraph(TensorDictSequential):
    """Built by :meth:`ControlGraph.compile`; do not instantiate directly."""

    def __init__(self, modules, *, graph, order, dims, drivers, dtype, state_dim, action_dim,
                 observation_key="observation", state_key=None, state_interface=None, runs=None, env_batch=None):
        state_key = observation_key if state_key is None else state_key
        iface = ActionInterface([_driver_key(d, state_key) for d in drivers])
        front = [] if state_interface is None else [state_interface]
        super().__init__(*front, *[m for _, m in modules], iface)
        self.graph, self.order, self.dims = graph, list(order), dict(dims)
        self.drivers, self.dtype = list(drivers), dtype
        self.state_dim, self.action_dim = state_dim, action_dim
        self.observation_key, self.state_key = observation_key, state_key
        self.runs, self.env_batch = runs, env_batch    # R, and the [R, E] of the env given to compile
        self.state_interface = state_interface
        self._blocks = front + [m for _, m in modules]
        self.blocks = {n: m for n, m in modules if not n.endswith("/tail")}
        self.action_interface = iface

    # ------------------------------------------------------------------ device
    @property
    def device(self) -> torch.device:
        """The device the graph was put on by :meth:`to` (``cpu`` until then)."""
        return getattr(self, "_device", torch.device("cpu"))

    def to(self, *args, **kwargs):
        """``nn.Module.to``; with a device (``graph.to("cuda")``, ``graph.to(device=...)``), everything
        the graph holds goes there too: policies, learners, features, exploration modules, replay
        buffers' storage, optimizer state, and the owned generators (re-made on the device from their
        seeds), by :func:`~hcgl_torchrl.runtime.device.move_to_device`.  The device is checked first
        (:func:`~hcgl_torchrl.runtime.device.resolve_device`: a CUDA request without CUDA is a one-line
        error).  Pass the env the same device (``device=`` of the env classes in ``envs/``)."""
        from ..runtime.device import move_to_device, resolve_device

        dev = kwargs.get("device", args[0] if args and isinstance(args[0], (str, torch.device)) else None)
        if dev is None:
            return super().to(*args, **kwargs)
        dev = resolve_device(dev)
        super().to(*args, **kwargs)
        move_to_device(self, dev)
        self._device = dev
        return self

    # ------------------------------------------------------------------ control cycle
    def forward(self, tensordict: TensorDictBase, *args, **kwargs) -> TensorDictBase:
        for m in self._blocks:
            try:
                m.forward(tensordict)
            except Exception as err:   # name the block (a try costs nothing when nothing is raised)
                raise block_error(m, err) from err
        self.action_interface.forward(tensordict)
        return tensordict

    @contextmanager
    def _terminal_mode(self):
        for m in self._blocks:
            m._terminal_mode = True
        try:
            yield
        finally:
            for m in self._blocks:
                m._terminal_mode = False

    @torch.no_grad()
    def terminal_cycle(self, next_td: TensorDictBase) -> TensorDictBase:
        """Evaluate the graph without decisions on a done step's next state (the cycle the
        environment reset skips), so that reward edges see the last reward of an episode."""
        td = next_td.copy()
        td.set(K.IS_INIT_KEY, torch.zeros((*td.batch_size, 1), dtype=torch.bool, device=td.device))
        with self._terminal_mode():
            for m in self._blocks:
                try:
                    m.forward(td)
                except Exception as err:
                    raise block_error(m, err, " in the terminal cycle of a done step") from err
        return td

    # ------------------------------------------------------------------ environment side
    def carried_specs(self) -> dict:
        """Every carried key -> (trailing shape, dtype, default on reset)."""
        specs = {}
        if self.action_dim is not None:
            specs[K.LAST_ACTION_KEY] = ((self.action_dim,), None, 0.0)
        for m in self._blocks:
            for entry, c in m.carried().items():
                specs[m.carried_key(entry)] = (tuple(c.shape), c.dtype, c.default)
            if m.raises_alarm:
                specs[K.alarm_key(m.name)] = ((1,), torch.bool, False)
        return specs

    def make_primer(self):
        """The ``TensorDictPrimer`` that declares and resets every carried key."""
        return make_primer_from_specs(self.carried_specs(), self.dtype)

    def make_transforms(self, fused: bool = True):
        """What the env needs for this graph: ``is_init``, the reward interface and the carried keys.
        ``fused=True``: one :class:`GraphEnvTransform`; ``False``: the stock TorchRL pieces
        ``Compose(InitTracker(), RewardInterface(), self.make_primer())`` (same values, slower)."""
        if fused:
            return GraphEnvTransform(self.carried_specs(), self.dtype)
        return make_graph_transforms(self.make_primer())

    def wrap_env(self, env, fused: bool = True, lean: bool = True) -> TransformedEnv:
        """``GraphEnv(as_runs_env(env, self.runs), self.make_transforms(fused), lean=lean)``: the env
        mapped onto ``[R, E]`` by the rule of :mod:`~hcgl_torchrl.graph.runs` (an ``[R, E]`` env
        unchanged), with the graph's transforms (by default the fused :class:`GraphEnvTransform`).
        :class:`~hcgl_torchrl.graph.env.GraphEnv` is a ``TransformedEnv`` whose
        ``step_and_maybe_reset`` takes a lean path with the same results (``lean=False``: TorchRL's)."""
        from .env import GraphEnv
        from .runs import as_runs_env

        runs = getattr(self, "runs", None)
        try:
            env = as_runs_env(env, runs)
        except ValueError as err:
            raise ValueError(f"wrap_env: this graph was compiled for runs={runs}; {err}") from None
        return GraphEnv(env, self.make_transforms(fused), lean=lean)

    # ------------------------------------------------------------------ learning
    def control_blocks(self) -> dict[str, ControlBlock]:
        return {n: b for n, b in self.blocks.items() if isinstance(b, ControlBlock)}

    def induced(self, batch: TensorDictBase) -> dict:
        """Induced data (:class:`~hcgl_torchrl.induced.InducedData`) of every control block with a
        reward edge, from a collected ``[*B, T]`` batch; episodes may straddle successive batches."""
        from ..induced import InducedEnvironment, extract_all

        if not hasattr(self, "_extractors") or self._extractors is None:
            self._extractors = {n: InducedEnvironment(self, n) for n, b in self.control_blocks().items()
                                if b.reward_key is not None}
            self._consumed = None
        self._check_not_consumed(batch)
        return extract_all(self, self._extractors, batch)

    def __getstate__(self):
        # the weak reference to the last consumed batch does not pickle (checkpoints pickle the agent);
        # a resumed run never sees that batch again
        state = self.__dict__.copy()
        state.pop("_consumed", None)
        return state

    def _check_not_consumed(self, batch: TensorDictBase) -> None:
        """Successive calls take successive batches (an episode may straddle two): the same,
        unchanged batch twice would be read as its own continuation and emit bogus transitions."""
        probe = [batch.get(k, None) for k in (K.IS_INIT_KEY, ("next", "done"))]
        probe += [batch.get(K.record_key(n, "in"), None) for n in self._extractors]
        probe = [p for p in probe if p is not None]
        prev = getattr(self, "_consumed", None)
        # the same object (alive: a weak reference) with unchanged content; a collector that refills
        # one buffer in place (return_same_td) gives the same object with new content
        if (prev is not None and prev[0]() is batch and len(prev[1]) == len(probe)
                and all(a.shape == b.shape and torch.equal(a, b) for a, b in zip(prev[1], probe))):
            raise ValueError("induced(batch): this batch was already consumed by the previous call (each call "
                             "continues the episodes of the call before, so the same batch twice would emit "
                             "bogus transitions); keep the result of the first call, or call "
                             "policy.reset_induced() first to read it again from scratch")
        self._consumed = (weakref.ref(batch), [p.clone() for p in probe])

    def reset_induced(self) -> None:
        """Forget unfinished induced transitions (call when data stops being contiguous, e.g.
        between training and evaluation phases); learners drop their unfinished episodes too."""
        self._extractors = None
        for b in self.control_blocks().values():
            drop = getattr(b.learner, "drop_incomplete", None)
            if drop is not None:
                drop()

    def learn(self, batch: TensorDictBase) -> dict:
        """Extract every block's induced data and pass it to the learners that are learning
        (training mode, not frozen).  Returns ``{block: stats}`` for learners that reported."""
        stats = {}
        for n, data in self.induced(batch).items():
            b = self.blocks[n]
            if b.learning:
                try:
                    s = b.learner.observe(data)
                except Exception as err:
                    if hasattr(err, "add_note"):  # name the block whatever the learner says
                        err.add_note(f"raised by the learner {type(b.learner).__name__} of control block {n!r}")
                    raise
                if s:
                    stats[n] = s
        return stats

    def block(self, name: str) -> Block:
        try:
            return self.blocks[name]
        except KeyError:
            raise KeyError(f"no block named {name!r}; blocks: {sorted(self.blocks)}") from None

    # ------------------------------------------------------------------ reporting
    def describe(self) -> str:
        from .diagram import describe

        return describe(self)

    def to_mermaid(self) -> str:
        from .diagram import to_mermaid

        return to_mermaid(self.graph)

    def to_dot(self) -> str:
        from .diagram import to_dot

        return to_dot(self.graph)
