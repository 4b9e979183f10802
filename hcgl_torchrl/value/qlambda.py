"""Watkins Q(lambda) with linear features, batched over runs and environments (thesis §4.3.1,
the Ghavamzadeh baseline's high level: gamma 0.99, lambda 0.9, lr 0.08, epsilon-greedy on a 20x20
tiling).

For each environment's induced transitions ``(x_k, u_k, r_k, x'_k, N_k)`` in time order (thesis
§3.10 SMDP form, Sutton & Barto 2nd ed. §12.10 with linear ``Q = phi^T W``):

1. ``e <- e * lambda * gamma^{N_{k-1}}`` if ``u_k`` is greedy in ``x_k`` and ``x_k`` continues the
   episode, else ``e <- 0`` (Watkins: cut the trace after an exploratory action);
2. ``e[:, u_k] += phi(x_k)`` (accumulating) or ``e[active, :] = 0; e[active, u_k] = 1``
   (replacing, for binary features);
3. ``delta = r_k + gamma^{N_k} (1 - absorbing_k) max_u Q(x'_k, u) - Q(x_k, u_k)``;
4. ``W_r <- W_r + lr * sum_e delta_{r,e} e_{r,e}``.

``gamma^N`` becomes a fixed ``gamma`` with ``target="mdp"``.  The ``E`` environments of a run share
its weights: step ``k`` of every environment is applied together (one Python step per decision
index within a batch, vectorised over runs and environments).  Traces (``[R, E, F, A]``) carry over
from one ``observe`` to the next, so episodes may straddle batches.
"""
from __future__ import annotations

from dataclasses import dataclass

import torch

from .base import ValueLearner, check_target_options, positive_int
from .networks import LinearQ

__all__ = ["QLambdaConfig", "QLambdaLearner"]


@dataclass
class QLambdaConfig:
    gamma: float = 0.99
    """Per-step discount (``"smdp"``) or fixed discount (``"mdp"``)."""
    lam: float = 0.9
    """Trace decay lambda."""
    lr: float = 0.08
    """Step size (not divided by the number of active features)."""
    traces: str = "accumulating"
    """``"accumulating"`` or ``"replacing"``."""
    target: str = "smdp"
    """``"smdp"``: ``gamma ** n_steps``; ``"mdp"``: fixed ``gamma``."""
    local_terminal: str = "absorbing"
    """Local (induced-episode) end: ``"absorbing"`` (no bootstrap) or ``"truncation"``."""

    def __post_init__(self):
        check_target_options(self)
        if self.traces not in ("accumulating", "replacing"):
            raise ValueError(f"QLambdaConfig.traces must be 'accumulating' or 'replacing', got {self.traces!r}")
        if not 0.0 <= float(self.lam) <= 1.0:
            raise ValueError(f"QLambdaConfig.lam must be in [0, 1], got {self.lam!r}")


class QLambdaLearner(ValueLearner):
    """Watkins Q(lambda) on :class:`LinearQ` for ``n_runs x n_envs`` environments.

    ``features`` maps the block state to ``phi`` (e.g. :class:`hcgl_torchrl.features.Tiles`, one-hot output;
    ``None``: the block state is ``phi``); ``policy`` shares the weights.  ``observe(data)`` (the loop
    of :class:`~.base.ValueLearner`) applies the batch's transitions in time order and logs
    ``td_error`` (mean |delta| over the batch), ``transitions`` (seen so far) and ``exploration``
    (mean epsilon).
    """

    config_class = QLambdaConfig

    def __init__(self, n_features: int, n_actions: int, n_runs: int = 1, n_envs: int = 1,
                 config: QLambdaConfig | None = None, features=None, exploration=None, in_dim: int | None = None,
                 **overrides):
        super().__init__(n_actions, n_runs, config, **overrides)
        self.n_features = positive_int(n_features, "n_features", type(self).__name__)
        self.n_envs = positive_int(n_envs, "n_envs", type(self).__name__)
        self.qnet = LinearQ(self.n_runs, self.n_features, self.n_actions, features)
        if in_dim is None and features is None:
            in_dim = self.n_features
        self.make_policy(self.qnet, exploration, in_dim=in_dim)
        W = self.qnet.weight
        self.traces = torch.zeros(self.n_runs, self.n_envs, self.n_features, self.n_actions, dtype=W.dtype)
        self.decay = torch.zeros(self.n_runs, self.n_envs, dtype=W.dtype)   # 0: next transition starts an episode
        self.n_transitions = 0

    # ------------------------------------------------------------------ batching by time
    def _by_step(self, tr):
        """Pad the flat transitions to ``[R * E, K]`` slots in time order per environment."""
        bi = tr["batch_index"].long()
        if int(bi[:, 1].min()) < 0 or int(bi[:, 1].max()) >= self.n_envs:   # runs: checked by ValueLearner
            raise ValueError(f"{self._where()}: transitions of environments {int(bi[:, 1].min())}.."
                             f"{int(bi[:, 1].max())} but the learner keeps traces for n_envs={self.n_envs}; "
                             f"build it with n_envs = the graph's environments per run")
        row = bi[:, 0] * self.n_envs + bi[:, 1]
        t = tr["t"].long()
        order = torch.argsort(row * (int(t.max()) + 1) + t)
        row_s = row[order]
        per_row = torch.bincount(row_s, minlength=self.n_runs * self.n_envs)
        rank = torch.arange(row_s.numel(), device=row_s.device) - (torch.cumsum(per_row, 0) - per_row)[row_s]
        K = int(per_row.max())
        slot = torch.full((self.n_runs * self.n_envs, K), -1, dtype=torch.long, device=row_s.device)
        slot[row_s, rank] = order
        return slot, K

    def learn(self, tr, counts) -> dict:
        """Steps 1-4 of the module docstring for every transition of the batch, in time order."""
        cfg, W = self.cfg, self.qnet.weight.data
        R, E, A = self.n_runs, self.n_envs, self.n_actions
        slot, K = self._by_step(tr)
        M = tr.batch_size[0]
        a_all = self.actions(tr)
        r_all = tr["reward"].reshape(M).to(W.dtype)
        term, local = tr["terminated"].reshape(M).bool(), tr["local_terminal"].reshape(M).bool()
        absorbing = term | local if cfg.local_terminal == "absorbing" else term
        disc = (torch.full((M,), cfg.gamma, dtype=W.dtype, device=W.device) if cfg.target == "mdp"
                else cfg.gamma ** tr["n_steps"].reshape(M).to(W.dtype))
        last = tr["last"].reshape(M).bool()
        phi_all = self.qnet.phi(tr["state"])
        phin_all = self.qnet.phi(tr["next_state"])
        abs_err = torch.zeros((), dtype=W.dtype, device=W.device)
        for k in range(K):
            idx = slot[:, k]
            valid = (idx >= 0).reshape(R, E)
            j = idx.clamp(min=0)
            phi, phin = phi_all[j].reshape(R, E, -1), phin_all[j].reshape(R, E, -1)
            onehot = torch.nn.functional.one_hot(a_all[j], A).reshape(R, E, A).to(W.dtype)
            q = torch.bmm(phi, W)                                        # [R, E, A]
            q_sa = (q * onehot).sum(-1)
            greedy = q_sa >= q.max(-1).values
            keep = (self.decay * greedy).unsqueeze(-1).unsqueeze(-1)
            e = torch.where(valid[..., None, None], self.traces * keep, self.traces)
            add = phi.unsqueeze(-1) * onehot.unsqueeze(-2)               # [R, E, F, A]
            if cfg.traces == "accumulating":
                e = e + add * valid[..., None, None]
            else:
                active = (phi > 0).unsqueeze(-1) & valid[..., None, None]
                e = torch.where(active, add, e)
            q_next = torch.bmm(phin, W).max(-1).values
            g = disc[j].reshape(R, E)
            target = r_all[j].reshape(R, E) + g * (~absorbing[j].reshape(R, E)) * q_next
            delta = (target - q_sa) * valid
            W += cfg.lr * torch.einsum("re,refa->rfa", delta, e)
            self.traces = e
            self.decay = torch.where(valid, torch.where(last[j].reshape(R, E), torch.zeros_like(g), cfg.lam * g),
                                     self.decay)
            abs_err = abs_err + delta.abs().sum()
        if not bool(torch.isfinite(W).all()):
            raise FloatingPointError(f"{self._where()}: Q(lambda) weights became non-finite; lower lr (divide it "
                                     f"by the number of active features) or rescale rewards")
        self.n_transitions += M
        return {"td_error": float(abs_err) / M, "transitions": self.n_transitions}

    def algorithm_state(self) -> dict:
        return {"weight": self.qnet.weight.detach().clone(), "traces": self.traces.clone(),
                "decay": self.decay.clone(), "n_transitions": self.n_transitions}

    def load_algorithm_state(self, state: dict) -> None:
        with torch.no_grad():
            self.qnet.weight.copy_(state["weight"])
        self.traces, self.decay = state["traces"].clone(), state["decay"].clone()
        self.n_transitions = state["n_transitions"]
