"""Black-box policy search (thesis §2.1, §3.9): PGPE, RWR and episodic REPS, batched over runs.

:class:`BlackBoxLearner` owns the loop: each episode's parameters ``theta_i`` (carried by
:class:`~hcgl_torchrl.policies.BlackBoxPolicy`, read from ``transitions["policy"][key]`` at the
episode's first decision) and return ``J_i`` (over the block's decisions, see
:class:`~.base.EpisodicLearner`) go to the algorithm's :meth:`BlackBoxLearner.new_params`, which
returns the distribution's new ``rho [R, n_params]``; only the ready runs take it.
"""
from __future__ import annotations

import torch

from .base import EpisodicLearner
from .baselines import optimal_baseline
from .buffer import EpisodeBatch
from .reps import reps_weights
from .steps import as_step_rule

__all__ = ["BlackBoxLearner", "PGPE", "RWR", "REPS"]


class BlackBoxLearner(EpisodicLearner):
    """Base of PGPE, RWR and REPS.

    Args:
        distribution: the parameter distribution ``D_rho`` shared with the ``BlackBoxPolicy``.
        n_episodes: episodes per run between two updates.
        gamma, discount: see :class:`~.base.EpisodicLearner`.
        key: the carried policy-state entry holding ``theta``.
    """

    def __init__(self, distribution, n_episodes: int, gamma: float = 1.0, discount: str = "decision",
                 key: str = "theta"):
        super().__init__(distribution.n_runs, n_episodes, gamma, discount)
        self.distribution, self.key = distribution, key

    def transition_fields(self, tr) -> dict:
        pol = tr.get("policy", None)
        if pol is None or self.key not in pol.keys():
            raise KeyError(f"{self._where()}: the induced transitions carry no ('policy', {self.key!r}); "
                           f"wrap the block's policy in BlackBoxPolicy(policy, distribution)")
        theta = pol[self.key].to(self.distribution.dtype)
        return {"theta": theta, **self.first_fields(theta, tr["run"], tr["step"] == 0)}

    def first_fields(self, theta, runs, first) -> dict:
        """Extra fields computed at arrival (on the episodes' first transitions)."""
        return {}

    def new_params(self, theta: torch.Tensor, J: torch.Tensor, batch: EpisodeBatch) -> tuple[torch.Tensor, dict]:
        """``(rho [R, n_params], stats)`` from ``theta [R, n, P]`` and ``J [R, n]``."""  # pragma: no cover
        raise NotImplementedError

    def update(self, batch: EpisodeBatch) -> dict:
        theta, J = batch.first("theta"), batch.returns
        old = self.distribution.get_params()
        new, extra = self.new_params(theta, J, batch)
        new = new.to(old.dtype)
        self._check_update(new, batch.ready, "distribution parameters")
        self.distribution.set_params(torch.where(batch.ready.unsqueeze(-1), new, old))
        stats = self._return_stats(batch)
        stats.update({k: self._per_run(v, batch.ready) for k, v in extra.items()})
        stats["std_mean"] = self._per_run(self.distribution.std().mean(-1), batch.ready)
        return stats


class PGPE(BlackBoxLearner):
    """Policy Gradients with Parameter-based Exploration (Sehnke et al. 2010; thesis §2.1):

    ``g = 1/n sum_i grad_rho log p(theta_i|rho) (J_i - b)``, with the variance-minimising baseline
    per component ``b_k = sum_i (d_k log p_i)^2 J_i / sum_i (d_k log p_i)^2``
    (:func:`~.baselines.optimal_baseline`, as REINFORCE's); the step rule maps
    ``g`` to ``Delta rho``.  The score is taken at the distribution that drew ``theta_i`` (computed
    when the episode's first transition arrives).
    """

    def __init__(self, distribution, n_episodes: int, step, **kwargs):
        super().__init__(distribution, n_episodes, **kwargs)
        self.step = as_step_rule(step)

    def first_fields(self, theta, runs, first):
        score = theta.new_zeros(theta.shape[0], self.distribution.n_params)
        if bool(first.any()):
            score[first] = self.distribution.grad_log_prob(theta[first], runs=runs[first])
        return {"score": score}

    def estimate(self, batch: EpisodeBatch) -> torch.Tensor:
        """``g [R, n_params]``."""
        s, J = batch.first("score"), batch.returns.unsqueeze(-1)    # [R, n, P], [R, n, 1]
        b = optimal_baseline(s, J)                                   # [R, P]
        return (s * (J - b.unsqueeze(1))).mean(1)

    def new_params(self, theta, J, batch):
        g = self.estimate(batch)
        delta, size = self.step(g)
        return self.distribution.get_params() + delta, {"grad_norm": g.norm(dim=-1), "step_size": size}


class RWR(BlackBoxLearner):
    """Reward-Weighted Regression (Peters & Schaal 2007; thesis §2.1): weights
    ``w_i = exp(beta (J_i - max_j J_j))`` (the exponential transformation with temperature ``beta``;
    the shift only rescales the weights) and the weighted maximum-likelihood fit of the distribution
    (:meth:`~hcgl_torchrl.policies.distributions.DiagonalGaussianDistribution.mle`)."""

    def __init__(self, distribution, n_episodes: int, beta: float, **kwargs):
        super().__init__(distribution, n_episodes, **kwargs)
        self.beta = float(beta)

    def new_params(self, theta, J, batch):
        w = torch.exp(self.beta * (J - J.max(-1, keepdim=True).values))
        ess = w.sum(-1) ** 2 / (w * w).sum(-1)
        return self.distribution.mle(theta, w), {"ess": ess}


class REPS(BlackBoxLearner):
    """Episodic (black-box) Relative Entropy Policy Search (Peters et al. 2010; thesis §2.1): weights
    ``w_i ∝ exp(J_i / eta)`` with ``eta`` minimising the dual, so that ``KL(w || uniform) = eps``
    (:func:`~.reps.reps_weights`), then the weighted maximum-likelihood fit."""

    def __init__(self, distribution, n_episodes: int, eps: float, **kwargs):
        super().__init__(distribution, n_episodes, **kwargs)
        if eps <= 0:
            raise ValueError(f"REPS: eps (the KL bound) must be positive, got {eps!r}")
        self.eps = float(eps)

    def new_params(self, theta, J, batch):
        w, eta, kl = reps_weights(J, self.eps)
        return self.distribution.mle(theta, w), {"eta": eta, "kl": kl}
