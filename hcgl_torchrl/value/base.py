"""The loop shared by the value learners of control blocks (thesis §2.2, §3.7, §3.10).

:class:`ValueLearner` owns what :class:`~.dqn.DQNLearner` and :class:`~.qlambda.QLambdaLearner`
have in common, so that each keeps only its algorithm (DQN: replay, target network and TorchRL's
``DQNLoss``; Q(lambda): eligibility traces):

* settings: a config dataclass (:attr:`ValueLearner.config_class`) whose fields keyword overrides
  replace (:meth:`ValueLearner.make_config`), validated by the dataclass, unknown names refused;
* the block policy: :class:`~.policy.QPolicy` over the learner's Q-network with the exploration
  module (greedy by default), so every update is seen at the block's next decision;
* :meth:`ValueLearner.observe`: skip an empty batch, check the transitions' run indices, call the
  algorithm's :meth:`ValueLearner.learn`, then advance the exploration counters by each run's own
  decisions or complete episodes (:func:`~.schedules.counts_per_run`) and add the ``exploration``
  statistic (the mean epsilon / temperature over runs, for a scheduled module);
* ``state_dict`` / ``load_state_dict``: the algorithm's state (:meth:`ValueLearner.algorithm_state`)
  plus the exploration module's, tagged with the learner's class so a foreign state is refused.

Checkpoints do not go through ``state_dict``: :mod:`hcgl_torchrl.runtime.state` walks the learner's
attributes (parameters, traces, counters, generators), so whatever the algorithm keeps as an
attribute is saved and restored.
"""
from __future__ import annotations

from dataclasses import fields, replace

import torch

from .exploration import GreedyModule
from .policy import QPolicy
from .schedules import counts_per_run
from .transitions import LOCAL_TERMINAL, TARGETS, action_indices

__all__ = ["ValueLearner", "positive_int", "check_target_options"]


def check_target_options(cfg) -> None:
    """Validate the fields every value learner's config has: ``gamma`` in ``[0, 1]``, ``target`` in
    :data:`~.transitions.TARGETS`, ``local_terminal`` in :data:`~.transitions.LOCAL_TERMINAL`."""
    name = type(cfg).__name__
    if not 0.0 <= float(cfg.gamma) <= 1.0:
        raise ValueError(f"{name}.gamma must be in [0, 1], got {cfg.gamma!r}")
    if cfg.target not in TARGETS:
        raise ValueError(f"{name}.target must be one of {TARGETS}, got {cfg.target!r}")
    if cfg.local_terminal not in LOCAL_TERMINAL:
        raise ValueError(f"{name}.local_terminal must be one of {LOCAL_TERMINAL}, got {cfg.local_terminal!r}")


def positive_int(value, name: str, where: str) -> int:
    """``value`` as an ``int >= 1``, or a ``ValueError`` that names the argument and the learner."""
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        raise ValueError(f"{where}: {name} must be a positive int, got {value!r}")
    return int(value)


class ValueLearner:
    """Base of the value learners: settings, the block policy, the ``observe`` loop, state plumbing.

    A subclass sets :attr:`config_class`, builds its Q-network in ``__init__`` (after
    ``super().__init__``, which sets ``cfg``, ``n_actions`` and ``n_runs``), calls
    :meth:`make_policy` with it, and implements :meth:`learn` (one batch of induced transitions ->
    statistics), :meth:`algorithm_state` and :meth:`load_algorithm_state`.

    Args:
        n_actions: number of discrete actions (the block outputs the chosen index as ``[R, E, 1]``).
        n_runs: ``R``.
        config: an instance of :attr:`config_class` (``None``: its defaults).
        overrides: fields of the config to replace.
    """

    config_class: type = None
    """The dataclass of the algorithm's settings."""

    def __init__(self, n_actions: int, n_runs: int = 1, config=None, **overrides):
        self.cfg = self.make_config(config, overrides)
        self.n_actions = positive_int(n_actions, "n_actions", type(self).__name__)
        self.n_runs = positive_int(n_runs, "n_runs", type(self).__name__)
        self.block: str | None = None

    # ------------------------------------------------------------------ construction
    @classmethod
    def make_config(cls, config=None, overrides: dict | None = None):
        """``config`` (default: ``config_class()``) with the fields in ``overrides`` replaced."""
        name, cfg_cls = cls.__name__, cls.config_class
        if config is None:
            config = cfg_cls()
        elif not isinstance(config, cfg_cls):
            raise TypeError(f"{name}: config must be a {cfg_cls.__name__}, got {type(config).__name__}; "
                            f"pass {cfg_cls.__name__}(...) or give its fields as keywords")
        overrides = overrides or {}
        unknown = sorted(set(overrides) - {f.name for f in fields(cfg_cls)})
        if unknown:
            raise TypeError(f"{name}: unknown setting(s) {unknown}; the fields of {cfg_cls.__name__} are "
                            f"{[f.name for f in fields(cfg_cls)]}")
        return replace(config, **overrides)

    def make_policy(self, qnet: torch.nn.Module, exploration=None, in_dim: int | None = None) -> None:
        """Set ``exploration`` (default :class:`~.exploration.GreedyModule`) and ``policy``, the block's
        :class:`~.policy.QPolicy` sharing ``qnet``."""
        self.exploration = exploration if exploration is not None else GreedyModule()
        self.policy = QPolicy(qnet, self.n_actions, self.exploration, in_dim=in_dim)

    # ------------------------------------------------------------------ hooks
    def learn(self, tr, counts: dict) -> dict:  # pragma: no cover - abstract
        """Learn from the non-empty induced transitions ``tr`` ``[M]``; ``counts``: decisions and
        complete episodes per run (``[R]`` each); return the statistics of this call."""
        raise NotImplementedError

    def algorithm_state(self) -> dict:  # pragma: no cover - abstract
        """The algorithm's own state (parameters, optimiser, counters) as a dict of copies."""
        raise NotImplementedError

    def load_algorithm_state(self, state: dict) -> None:  # pragma: no cover - abstract
        """Write :meth:`algorithm_state`'s dict back."""
        raise NotImplementedError

    # ------------------------------------------------------------------ the loop
    def observe(self, data) -> dict | None:
        """Consume a block's :class:`~hcgl_torchrl.induced.InducedData`: learn from its transitions,
        advance exploration; return the statistics (``None`` for a batch without transitions)."""
        tr = data.transitions
        if tr.batch_size[0] == 0:
            return None
        self.block = getattr(data, "block", None)
        self._check_runs(tr)
        counts = counts_per_run(data, self.n_runs)
        stats = self.learn(tr, counts)
        self.exploration.step(counts)
        if hasattr(self.exploration, "value"):
            stats["exploration"] = float(self.exploration.value().mean())
        return stats

    # ------------------------------------------------------------------ helpers
    def _where(self) -> str:
        return type(self).__name__ + ("" if self.block is None else f" of block {self.block!r}")

    def _check_runs(self, tr) -> None:
        run = tr["run"]
        lo, hi = int(run.min()), int(run.max())
        if lo < 0 or hi >= self.n_runs:
            raise ValueError(f"{self._where()}: transitions of runs {lo}..{hi} but the learner was built for "
                             f"n_runs={self.n_runs}; build it with the graph's number of runs")

    def actions(self, tr) -> torch.Tensor:
        """The transitions' action indices, int64 ``[M]``, checked to lie in ``[0, n_actions)``."""
        return action_indices(tr["action"], self.n_actions, self._where())

    # ------------------------------------------------------------------ persistence
    def state_dict(self) -> dict:
        """The algorithm's state, the exploration module's (counters, generator) and the class name."""
        return {**self.algorithm_state(), "exploration": self.exploration.state_dict(),
                "learner": type(self).__name__}

    def load_state_dict(self, state: dict) -> None:
        """Restore :meth:`state_dict`'s dict (from a learner of this class built with the same sizes)."""
        name = type(self).__name__
        saved = state.get("learner", name)
        if saved != name:
            raise ValueError(f"{name}.load_state_dict: the state was saved by a {saved}; load it into a {saved}")
        try:
            self.load_algorithm_state(state)
            self.exploration.load_state_dict(state["exploration"])
        except KeyError as err:
            raise ValueError(f"{name}.load_state_dict: the state has no entry {err}; pass the dict that "
                             f"{name}.state_dict() returned") from None
