"""Any ``torchrl.objectives.LossModule`` as the learner of a control block (thesis §4.1.3: a control
block's learner sees only its induced environment).

:class:`LossLearner` takes a loss built from ordinary single-run TorchRL networks and

1. makes its networks per run (:func:`~.stacking.stack_loss_networks`: ``R`` independent copies,
   updated together in one optimiser step, the loss scaled by ``R`` so run ``r``'s gradient is its
   own batch mean's);
2. maps the block's induced fields onto the loss's keys (:mod:`.keys`; a key it cannot feed is a
   one-line error at construction);
3. feeds it: **off-policy** losses (SAC, TD3, DDPG, DQN, ...) from a per-run TorchRL replay buffer
   (:class:`~hcgl_torchrl.value.RunReplayBuffer`, ``[R, B]`` batches), with the SMDP discount
   ``gamma ** n_steps`` through TorchRL's TD(0) estimator (``steps_to_next_obs``); **on-policy**
   losses (``PPOLoss``/``ClipPPOLoss``/``A2CLoss``/``ReinforceLoss``) from the block's transitions
   since the last update, ``frames_per_update`` per run laid out ``[R, n]`` in time order, the
   advantage from TorchRL's GAE (which also raises ``gamma`` to ``steps_to_next_obs``; lambda
   weighs decisions), the log-probability recorded by the policy when it acted;
4. steps the optimiser and the target updater (``("soft", eps)`` -> ``SoftUpdate``, ``("hard", N)``
   -> ``HardUpdate`` every ``N`` gradient steps);
5. runs every random draw of the update inside an owned RNG (:class:`~.policy.OwnedRNG`), the
   policy's draws inside another: pickling the learner (as checkpoints do) and continuing is exact,
   and the global torch RNG is left alone.

``observe`` is called only while the block learns (``ControlBlock.learning``: training mode, not
frozen); in evaluation the policy acts deterministically (:mod:`.policy`).
"""
from __future__ import annotations

import torch
from torchrl.objectives import A2CLoss, DQNLoss, HardUpdate, PPOLoss, ReinforceLoss, SoftUpdate, ValueEstimators

from ...value.dqn import OPTIMIZERS
from ...value.replay import RunReplayBuffer
from ...value.schedules import counts_per_run
from ...value.transitions import LOCAL_TERMINAL
from .keys import check_loss_keys, loss_replay_keys, loss_rows
from .policy import LossPolicy, OwnedRNG
from .stacking import RunLinear, stack_loss_networks

__all__ = ["LossLearner", "ON_POLICY"]

ON_POLICY = (PPOLoss, A2CLoss, ReinforceLoss)


def _first_linear(module):
    return next((m for m in module.modules() if isinstance(m, RunLinear)), None)


class LossLearner:
    """See the module docstring.

    Args:
        loss_module: a TorchRL ``LossModule`` (its networks single-run; made per run here).
        n_runs: ``R``.
        optimizer / lr / optimizer_kwargs: one optimiser over all the loss's parameters
            (``"adam"``, ``"rmsprop"``, ``"sgd"``); the total loss is the sum of its ``loss_*`` terms.
        batch_size: off-policy: transitions per run per gradient step; on-policy: minibatch per run.
        initial_size: off-policy: no update until every run holds this many transitions.
        max_size: off-policy: replay capacity per run.
        updates_per_decision: off-policy: gradient steps per new decision (mean over runs).
        target_update: ``("soft", eps)``, ``("hard", N)`` or ``None``.
        gamma: discount per environment step (``smdp``) or per decision.
        smdp: discount ``gamma ** n_steps`` (TorchRL TD(0)/TD(1)/TD(lambda)/GAE read ``steps_to_next_obs``);
            ``False``: a fixed ``gamma`` per decision.
        local_terminal: ``"absorbing"`` (a local episode end stops bootstrapping) or ``"truncation"``.
        value_estimator: ``None`` keeps the loss's; default TD(0) off-policy, GAE on-policy.
        gae_lambda / frames_per_update / epochs: on-policy: GAE lambda, transitions per run per
            update, passes over them.
        observation_key: the key the loss's networks read the block state from.
        in_dim / n_actions: block state size (default: the actor's first layer); ``n_actions`` for a
            discrete (DQN) block.
        policy_kwargs: passed to :class:`~.policy.LossPolicy` (``sigma``, ``low``, ``high``,
            ``exploration``).
        seed: network init (run ``r``: ``seed + r``), replay sampling ``seed + 10_007``, update RNG
            ``seed + 20_011``, policy RNG ``seed + 30_011``.
    """

    def __init__(self, loss_module, n_runs: int, *, optimizer: str = "adam", lr: float = 3e-4,
                 optimizer_kwargs: dict | None = None, batch_size: int = 256, initial_size: int = 1000,
                 max_size: int = 100_000, updates_per_decision: float = 1.0, target_update=("soft", 0.995),
                 gamma: float = 0.99, smdp: bool = True, local_terminal: str = "absorbing", value_estimator="default",
                 gae_lambda: float = 0.95, frames_per_update: int = 1024, epochs: int = 4,
                 observation_key="observation", in_dim: int | None = None, n_actions: int | None = None,
                 policy_kwargs: dict | None = None, seed: int = 0, storage: str = "tensor"):
        if not isinstance(n_runs, int) or n_runs < 1:
            raise ValueError(f"LossLearner: n_runs must be a positive int, got {n_runs!r}")
        if optimizer not in OPTIMIZERS:
            raise ValueError(f"LossLearner: optimizer must be one of {sorted(OPTIMIZERS)}, got {optimizer!r}")
        if local_terminal not in LOCAL_TERMINAL:
            raise ValueError(f"LossLearner: local_terminal must be one of {LOCAL_TERMINAL}, got {local_terminal!r}")
        if not 0 < initial_size <= max_size or batch_size < 1 or updates_per_decision <= 0:
            raise ValueError(f"LossLearner: need 0 < initial_size <= max_size, batch_size >= 1 and "
                             f"updates_per_decision > 0; got {initial_size}, {max_size}, {batch_size}, {updates_per_decision}")
        self.loss_module = loss = loss_module
        self.n_runs, self.gamma, self.smdp, self.local_terminal = n_runs, float(gamma), bool(smdp), local_terminal
        self.batch_size, self.initial_size, self.updates_per_decision = int(batch_size), int(initial_size), float(updates_per_decision)
        self.on_policy = isinstance(loss, ON_POLICY)
        self.frames_per_update, self.epochs, self.n_actions = int(frames_per_update), int(epochs), n_actions
        if self.on_policy and self.frames_per_update % self.batch_size:
            raise ValueError(f"LossLearner: frames_per_update={frames_per_update} must be a multiple of batch_size="
                             f"{batch_size} (minibatches per run)")
        if self.on_policy and n_runs > 1 and getattr(loss, "normalize_advantage", False) and \
                0 not in tuple(getattr(loss, "normalize_advantage_exclude_dims", ()) or ()):
            raise ValueError(f"LossLearner: {type(loss).__name__}(normalize_advantage=True) pools the advantage "
                             f"statistics of all {n_runs} runs; build it with normalize_advantage_exclude_dims=(0,)")
        # keys first: a loss the block cannot feed fails before any work
        self.keys = loss_replay_keys(loss, observation_key)
        self.log_prob_key = loss.tensor_keys.sample_log_prob if self.on_policy else None
        check_loss_keys(loss, self.keys, self.log_prob_key)
        self.stacked = stack_loss_networks(loss, n_runs, seed)
        if value_estimator == "default":
            if self.on_policy:
                loss.make_value_estimator(ValueEstimators.GAE, gamma=self.gamma, lmbda=float(gae_lambda))
            else:
                loss.make_value_estimator(ValueEstimators.TD0, gamma=self.gamma)
        elif value_estimator is not None:
            loss.make_value_estimator(value_estimator, gamma=self.gamma)
        self.target_updater = self._target_updater(target_update)
        self.optimizer = OPTIMIZERS[optimizer](list(loss.parameters()), lr=lr, **(optimizer_kwargs or {}))
        self.buffer = None if self.on_policy else RunReplayBuffer(n_runs, max_size, batch_size, seed=seed + 10_007,
                                                                  storage=storage)
        self.update_rng = OwnedRNG(seed + 20_011)
        self._perm = torch.Generator().manual_seed(seed + 40_009)
        self.policy = self._make_policy(in_dim, observation_key, dict(policy_kwargs or {}), seed + 30_011)
        self.n_updates, self._pending, self._onpolicy_rows = 0, 0.0, []

    # ------------------------------------------------------------------ construction helpers
    def _target_updater(self, spec):
        if spec is None:
            return None
        kind, value = spec
        if kind == "soft":
            return SoftUpdate(self.loss_module, eps=float(value))
        if kind == "hard":   # TorchRL copies on every (interval + 1)-th step
            return HardUpdate(self.loss_module, value_network_update_interval=int(value) - 1)
        raise ValueError(f"LossLearner: target_update must be ('soft', eps), ('hard', N) or None, got {spec!r}")

    def _make_policy(self, in_dim, observation_key, kw, seed) -> LossPolicy:
        loss = self.loss_module
        if isinstance(loss, DQNLoss):
            actor, kind = loss.value_network, "q"
            if self.n_actions is None:
                raise ValueError("LossLearner: a DQNLoss block needs n_actions= (the number of discrete actions)")
        else:
            actor = loss.__dict__.get("actor_network")
            if actor is None:
                raise ValueError(f"LossLearner: {type(loss).__name__} has no actor_network to act with")
            kind = "stochastic" if hasattr(actor, "get_dist") else "deterministic"
        if in_dim is None:
            first = _first_linear(actor)
            if first is None:
                raise ValueError("LossLearner: cannot infer the block state size; pass in_dim=")
            in_dim = first.in_features
        pol = LossPolicy(actor, kind, in_dim, 1, observation_key=observation_key, seed=seed,
                         action_key=getattr(loss.tensor_keys, "action", "action"),
                         record_log_prob=self.on_policy, **kw)
        pol.train(False)                     # dry run: deterministic, no draws
        pol.out_dim = int(pol(torch.zeros(self.n_runs, 1, in_dim)).shape[-1])
        pol.train(True)
        return pol

    # ------------------------------------------------------------------ learning
    @property
    def warm(self) -> bool:
        return bool((self.buffer.counts >= self.initial_size).all())

    def _dtype(self):
        return next(self.loss_module.parameters()).dtype

    def observe(self, data) -> dict | None:
        """Take the block's induced transitions; update when enough has arrived (see the class)."""
        tr = data.transitions
        if tr.batch_size[0] == 0:
            return None
        counts = counts_per_run(data, self.n_runs)
        explore = getattr(self.policy.exploration, "step", None)
        if explore is not None:
            explore(counts)
        rows = loss_rows(tr, self.keys, n_actions=self.n_actions, smdp=self.smdp, local_terminal=self.local_terminal,
                         dtype=self._dtype(), log_prob_key=self.log_prob_key)
        if self.on_policy:
            return self._observe_on_policy(rows)
        self.buffer.extend(rows)
        stats = {}
        if self.warm:
            self._pending += counts["decisions"].double().mean().item() * self.updates_per_decision
            n = int(self._pending)
            self._pending -= n
            if n:
                stats.update(self.update(n))
        stats["buffer_min"] = int(self.buffer.counts.min())
        return stats

    def _step(self, batch) -> dict:
        """One gradient step on an ``[R, B]`` batch (the loss's draws from the owned RNG)."""
        with self.update_rng:
            out = self.loss_module(batch)
        names = [k for k in out.keys() if k == "loss" or k.startswith("loss_")]
        total = sum(out.get(k) for k in names) * self.n_runs   # sum over runs of each run's mean
        if not torch.isfinite(total):
            raise FloatingPointError(
                f"LossLearner({type(self.loss_module).__name__}) update {self.n_updates}: non-finite loss "
                f"{ {k: out.get(k).item() for k in names} }; lower lr, rescale rewards or check the block's inputs "
                f"for NaN -- parameters were not changed")
        self.optimizer.zero_grad(set_to_none=True)
        total.backward()
        self.optimizer.step()
        if self.target_updater is not None:
            self.target_updater.step()
        self.n_updates += 1
        return {k: out.get(k).detach() for k in out.keys() if out.get(k).numel() == 1}

    def update(self, n: int = 1) -> dict:
        """``n`` off-policy gradient steps on all runs (each on its own replay rows)."""
        for _ in range(n):
            last = self._step(self.buffer.sample_runs())
        return {**{k: float(v) for k, v in last.items()}, "updates": self.n_updates}

    def _observe_on_policy(self, rows) -> dict | None:
        self._onpolicy_rows.append(rows)
        rows = torch.cat(self._onpolicy_rows)
        self._onpolicy_rows = [rows]
        per_run = torch.bincount(rows.get("run"), minlength=self.n_runs)
        n = self.frames_per_update
        if int(per_run.min()) < n:
            return {"frames_min": int(per_run.min())}
        self._onpolicy_rows = []                  # on-policy: every row is used once, then dropped
        batch = self._on_policy_batch(rows, per_run, n)
        with torch.no_grad(), self.update_rng:
            self.loss_module.value_estimator(batch)
        mb = self.batch_size
        for _ in range(self.epochs):
            perm = torch.randperm(n, generator=self._perm, device=self._perm.device)
            for j in range(0, n, mb):
                last = self._step(batch[:, perm[j:j + mb]])
        return {**{k: float(v) for k, v in last.items()}, "updates": self.n_updates}

    def _on_policy_batch(self, rows, per_run, n):
        """``[R, n]``: each run's oldest ``n`` rows ordered by (env, time); ``done`` also marks rows
        whose successor in the layout is not the next decision, so GAE never bootstraps across them."""
        key = (rows.get("run") * (1 << 20) + rows.get("env")) * (1 << 36) + rows.get("t")
        rows = rows[torch.argsort(key)]
        first = torch.cumsum(per_run, 0) - per_run
        idx = first.unsqueeze(1) + torch.arange(n).unsqueeze(0)
        batch = rows[idx.reshape(-1)].reshape(self.n_runs, n)
        env, t, steps = batch.get("env"), batch.get("t"), batch.get("n_steps")
        cont = (env[:, 1:] == env[:, :-1]) & (t[:, 1:] == t[:, :-1] + steps[:, :-1])
        cut = torch.cat([~cont, torch.ones_like(cont[:, :1])], 1).unsqueeze(-1)
        done = self.keys.done
        batch.set(done, batch.get(done) | cut)
        return batch.exclude("env", "t", "n_steps", "run")

    def drop_incomplete(self) -> None:
        """Called by ``reset_induced`` (data stops being contiguous): on-policy rows not yet used are dropped."""
        self._onpolicy_rows = []

    # ------------------------------------------------------------------ persistence
    def save_buffer(self, path) -> None:
        if self.buffer is not None:
            self.buffer.dumps(path)

    def load_buffer(self, path) -> None:
        if self.buffer is not None:
            self.buffer.loads(path)
