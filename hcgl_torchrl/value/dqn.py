"""DQN and Double DQN learners for control blocks (thesis §2.2, §3.10, §4.3.3), on TorchRL.

Per update, for ``R`` runs at once: ``sample_runs()`` draws ``[R, B]`` transitions (row ``r`` from
run ``r``'s replay data), ``torchrl.objectives.DQNLoss`` (``double_dqn`` for Double DQN) computes
the TD(0) target with the target network and the distance to ``Q(x, u)``, the optimiser steps and
``HardUpdate`` copies the online network into the target one every ``target_update`` steps.

Targets (TD(0) estimator of ``DQNLoss``):

* ``target="smdp"`` — thesis §3.10: ``y = r + gamma^N (1 - absorbing) max_u' Q_target(x', u')``
  with ``N`` the environment steps between the two decisions (``n_steps``, stored as TorchRL's
  ``steps_to_next_obs``, which its TD(0) estimator raises gamma to); ``r`` must be the discounted
  reward sum over those steps (a ``RewardAccumulator("discounted", gamma)`` on the reward edge).
* ``target="mdp"`` — the thesis's prey-predator approximation (§4.3.3): a ``"mean"`` accumulator and a
  fixed, adjusted ``gamma`` (``0.99 ** 10``); ``n_steps`` is ignored.
* Double DQN (van Hasselt et al. 2016): ``u* = argmax_u' Q_online(x', u')``,
  ``y = r + gamma^N (1 - absorbing) Q_target(x', u*)``.

The loss is the per-run mean over the batch, summed over runs, so each run's gradient is exactly
its own single-run gradient.  Absorbing vs. truncated: see :mod:`hcgl_torchrl.value.transitions`.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import torch
from torchrl.objectives import DQNLoss, HardUpdate, ValueEstimators

from .actor import StackedQValueActor
from .base import ValueLearner, check_target_options, positive_int
from .memory import keep_freed_memory
from .networks import StackedMLP
from .replay import RunReplayBuffer
from .transitions import ReplayKeys, to_replay

__all__ = ["DQNConfig", "DQNLearner", "make_optimizer"]

OPTIMIZERS = {"rmsprop": torch.optim.RMSprop, "adam": torch.optim.Adam, "sgd": torch.optim.SGD}


@dataclass
class DQNConfig:
    hidden: tuple = (300, 300)
    """Hidden layer sizes of the Q-network (prey-predator: 300, 300, ReLU)."""
    lr: float = 1e-3
    """Learning rate."""
    optimizer: str = "rmsprop"
    """``"rmsprop"``, ``"adam"`` or ``"sgd"`` (torch defaults otherwise; see ``optimizer_kwargs``)."""
    optimizer_kwargs: dict = field(default_factory=dict)
    """Extra keyword arguments of the optimiser."""
    loss_function: str = "smooth_l1"
    """``DQNLoss`` distance: ``"smooth_l1"`` (Huber, delta 1), ``"l2"`` or ``"l1"``."""
    batch_size: int = 500
    """Transitions per update *per run*."""
    initial_size: int = 5000
    """Warm-up: no update until every run holds this many transitions."""
    max_size: int = 100_000
    """Replay capacity per run (oldest overwritten)."""
    target_update: int = 200
    """Gradient steps between two hard copies online -> target."""
    double: bool = False
    """Double DQN target (online argmax, target value)."""
    gamma: float = 0.99
    """Per-step discount (``"smdp"``) or the adjusted fixed discount (``"mdp"``, e.g. ``0.99 ** 10``)."""
    target: str = "smdp"
    """``"smdp"``: ``gamma ** n_steps`` per transition; ``"mdp"``: fixed ``gamma``."""
    local_terminal: str = "absorbing"
    """How a local (induced-episode) end is treated: ``"absorbing"`` (no bootstrap) or ``"truncation"``."""
    decisions_per_update: float = 1.0
    """New decisions (per run, averaged over runs) per gradient step once warm (1: one step per decision)."""
    max_updates_per_observe: int | None = None
    """Cap on the gradient steps of one ``observe`` call (``None``: no cap)."""
    storage: str = "tensor"
    """Replay storage: ``"tensor"`` (RAM) or ``"memmap"`` (disk)."""
    seed: int = 0
    """Seeds the network initialisation (``seed``) and the replay sampling (``seed + 1``)."""

    def __post_init__(self):
        check_target_options(self)
        if self.optimizer not in OPTIMIZERS:
            raise ValueError(f"DQNConfig.optimizer must be one of {sorted(OPTIMIZERS)}, got {self.optimizer!r}")
        if not 0 < self.initial_size <= self.max_size:
            raise ValueError(f"DQNConfig: need 0 < initial_size <= max_size, got {self.initial_size}, {self.max_size}")
        if self.target_update < 1 or self.batch_size < 1 or self.decisions_per_update <= 0:
            raise ValueError("DQNConfig: target_update and batch_size must be >= 1, decisions_per_update > 0")


def make_optimizer(name: str, params, lr: float, **kwargs) -> torch.optim.Optimizer:
    return OPTIMIZERS[name](params, lr=lr, **kwargs)


class DQNLearner(ValueLearner):
    """DQN / Double DQN for a control block with ``n_actions`` discrete actions, ``R`` runs at once.

    Args:
        in_dim: size of the block state.
        n_actions: number of actions (the block outputs the index as a float ``[R, E, 1]``).
        n_runs: ``R``.
        config: :class:`DQNConfig`; keyword ``overrides`` replace its fields.
        exploration: a module of :mod:`~hcgl_torchrl.value.exploration` (default greedy); its
            schedule counters advance with the decisions / episodes this learner observes.
        qnet: a Q-network ``[R, *B, in_dim] -> [R, *B, n_actions]`` (default :class:`StackedMLP`).

    ``policy`` is the block's policy (shares ``qnet``).  ``observe(data)`` (the loop of
    :class:`~.base.ValueLearner`) stores the transitions in the replay buffer and, once warm, runs the
    gradient steps due; it logs ``loss`` (mean over runs of the batch loss of the last update call),
    ``td_error`` (mean squared TD error, last update), ``updates`` (gradient steps so far),
    ``buffer_min`` (smallest per-run replay size) and ``exploration`` (the mean epsilon /
    temperature), or only the last two during warm-up.
    """

    config_class = DQNConfig
    keys = ReplayKeys()

    def __init__(self, in_dim: int, n_actions: int, n_runs: int = 1, config: DQNConfig | None = None,
                 exploration=None, qnet: torch.nn.Module | None = None, **overrides):
        super().__init__(n_actions, n_runs, config, **overrides)
        cfg = self.cfg
        keep_freed_memory()            # process-wide: no page faults on the update's large temporaries
        self.in_dim = positive_int(in_dim, "in_dim", type(self).__name__)
        self.qnet = qnet if qnet is not None else StackedMLP(self.n_runs, self.in_dim, self.n_actions, cfg.hidden,
                                                             seed=cfg.seed)
        self.actor = StackedQValueActor(self.qnet, in_key=self.keys.observation)
        self.loss_module = DQNLoss(self.actor, loss_function=cfg.loss_function, delay_value=True,
                                   double_dqn=cfg.double, action_space="categorical")
        self.loss_module.make_value_estimator(ValueEstimators.TD0, gamma=cfg.gamma)
        # TorchRL's HardUpdate copies on every (interval + 1)-th step: interval = target_update - 1
        self.target_updater = HardUpdate(self.loss_module, value_network_update_interval=cfg.target_update - 1)
        self.optimizer = make_optimizer(cfg.optimizer, self.loss_module.parameters(), cfg.lr, **cfg.optimizer_kwargs)
        self.buffer = RunReplayBuffer(self.n_runs, cfg.max_size, cfg.batch_size, seed=cfg.seed + 1,
                                      storage=cfg.storage)
        self.make_policy(self.qnet, exploration, in_dim=self.in_dim)
        self.n_updates, self._pending = 0, 0.0

    # ------------------------------------------------------------------ learning
    @property
    def warm(self) -> bool:
        return bool((self.buffer.counts >= self.cfg.initial_size).all())

    def learn(self, tr, counts) -> dict:
        """Store the induced transitions; once warm, the gradient steps due (``decisions_per_update``)."""
        dtype = next(self.qnet.parameters()).dtype
        self.buffer.extend(to_replay(tr, self.n_actions, self.cfg.target, self.cfg.local_terminal, dtype,
                                     where=self._where()))
        stats = {}
        if self.warm:
            self._pending += counts["decisions"].double().mean().item() / self.cfg.decisions_per_update
            n = int(self._pending)
            self._pending -= n
            if self.cfg.max_updates_per_observe is not None:
                n = min(n, self.cfg.max_updates_per_observe)
            if n:
                stats.update(self.update(n))
        stats["buffer_min"] = int(self.buffer.counts.min())
        return stats

    def update(self, n: int = 1) -> dict:
        """``n`` gradient steps on all runs (each on its own replay data)."""
        R = self.n_runs
        for _ in range(n):
            batch = self.buffer.sample_runs()
            loss = self.loss_module(batch)["loss"] * R   # sum over runs of each run's mean loss
            if not torch.isfinite(loss):
                raise FloatingPointError(
                    f"{self._where()} update {self.n_updates}: non-finite loss {loss.item()} (rewards or Q-values "
                    f"overflowed); lower lr, rescale rewards or check the block's inputs for NaN — parameters "
                    f"were not changed")
            self.optimizer.zero_grad(set_to_none=True)
            loss.backward()
            self.optimizer.step()
            self.target_updater.step()
            self.n_updates += 1
        return {"loss": loss.item() / R, "td_error": batch.get("td_error").mean().item(), "updates": self.n_updates}

    # ------------------------------------------------------------------ persistence
    def save_buffer(self, path) -> None:
        self.buffer.dumps(path)

    def load_buffer(self, path) -> None:
        self.buffer.loads(path)

    def algorithm_state(self) -> dict:
        return {"loss_module": self.loss_module.state_dict(), "optimizer": self.optimizer.state_dict(),
                "target_counter": self.target_updater.counter, "n_updates": self.n_updates,
                "pending": self._pending}

    def load_algorithm_state(self, state: dict) -> None:
        self.loss_module.load_state_dict(state["loss_module"])
        self.optimizer.load_state_dict(state["optimizer"])
        self.target_updater.counter = state["target_counter"]
        self.n_updates, self._pending = state["n_updates"], state["pending"]
