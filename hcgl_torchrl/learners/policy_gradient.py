"""Step-based policy-gradient learners (thesis §2.1, §3.9, §3.10), batched over runs.

:class:`PolicyGradient` owns the loop: at arrival it stores each transition's score
``grad log pi_theta(u|x)`` (at the parameters that acted), and at an update it asks the estimator
(:meth:`PolicyGradient.estimate`) for ``g [R, P]``, turns it into a step with its step rule
(:mod:`.steps`) and applies it to the ready runs.  Each algorithm supplies only its estimator.
Notation: episode ``i`` of ``n``, decisions ``t < T_i``, ``psi_t = grad log pi(u_t|x_t)``, reward
``r_t`` (already accumulated between decisions in an SMDP), discount ``d_t = gamma^t``,
``J_i = sum_t d_t r_t``.
"""
from __future__ import annotations

import torch

from ..value.memory import keep_freed_memory
from .base import EpisodicLearner
from .baselines import safe_ratio as _ratio
from .buffer import EpisodeBatch
from .steps import as_step_rule

__all__ = ["PolicyGradient", "REINFORCE", "GPOMDP", "ENAC"]


class PolicyGradient(EpisodicLearner):
    """Base of REINFORCE, GPOMDP and eNAC.

    Args:
        policy: a stochastic policy with ``grad_log_prob(x, u, runs=)``, ``get_params`` and
            ``set_params`` (see :mod:`hcgl_torchrl.policies`).
        n_episodes: induced episodes per run between two updates.
        step: a step rule (:class:`~.steps.AdaptiveStep` or :class:`~.steps.FixedStep`), or a float
            learning rate.
        gamma, discount: see :class:`~.base.EpisodicLearner`.
    """

    def __init__(self, policy, n_episodes: int, step, gamma: float = 1.0, discount: str = "decision"):
        super().__init__(policy.n_runs, n_episodes, gamma, discount)
        self.policy, self.step = policy, as_step_rule(step)
        # process-wide: the dense [R, n, T, P] score batches reuse freed heap blocks instead of
        # faulting fresh pages in (values unchanged: hcgl_torchrl.value.memory)
        keep_freed_memory(large=True)

    def transition_fields(self, tr) -> dict:
        with torch.no_grad():
            return {"score": self.policy.grad_log_prob(tr["state"], tr["action"], runs=tr["run"])}

    def estimate(self, batch: EpisodeBatch) -> torch.Tensor:  # pragma: no cover - abstract
        """Gradient (or natural gradient) estimate ``[R, P]`` from ``batch``."""
        raise NotImplementedError

    def update(self, batch: EpisodeBatch) -> dict:
        g = self.estimate(batch)
        delta, size = self.step(g)
        old = self.policy.get_params()
        new = old + delta.to(old.dtype)
        self._check_update(new, batch.ready)
        self.policy.set_params(torch.where(batch.ready.unsqueeze(-1), new, old))
        stats = self._return_stats(batch)
        stats.update(grad_norm=self._per_run(g.norm(dim=-1), batch.ready),
                     step_size=self._per_run(size, batch.ready),
                     delta_norm=self._per_run(delta.norm(dim=-1), batch.ready))
        return stats

    @staticmethod
    def _summed_scores(batch: EpisodeBatch) -> torch.Tensor:
        """``sum_t psi_t`` over each episode's decisions, ``[R, n, P]``: the buffer's per-episode sum
        (``summed_fields``), or the masked sum of dense ``[R, n, T, P]`` scores."""
        if "score" in batch.sums:
            return batch.sums["score"]
        psi = batch.fields["score"]
        return torch.einsum("rntp,rnt->rnp", psi, batch.mask.to(psi.dtype))


class REINFORCE(PolicyGradient):
    """REINFORCE (Williams 1992; thesis §2.1) with the variance-minimising baseline per component:

    ``g_k = 1/n sum_i (sum_t psi_{t,k}) (J_i - b_k)``,
    ``b_k = sum_i (sum_t psi_{t,k})^2 J_i / sum_i (sum_t psi_{t,k})^2``.

    Only the summed scores ``sum_t psi_t`` are used, so the buffer sums them per episode
    (``summed_fields``) instead of padding ``[R, n, T, P]`` scores.
    """

    summed_fields = ("score",)

    def estimate(self, batch):
        s = self._summed_scores(batch)                        # [R, n, P]
        J = batch.returns.unsqueeze(-1)                      # [R, n, 1]
        b = _ratio((s * s * J).sum(1), (s * s).sum(1))       # [R, P]
        return (s * (J - b.unsqueeze(1))).mean(1)


class GPOMDP(PolicyGradient):
    """GPOMDP (Baxter & Bartlett 2001; thesis §3.10's SMDP form) with the variance-minimising
    baseline per decision index and component:

    ``g_k = 1/n sum_i sum_j (sum_{t<=j} psi_{t,k}) (d_j r_j - b_{j,k})``,
    ``b_{j,k} = sum_i (sum_{t<=j} psi_{t,k})^2 d_j r_j / sum_i (sum_{t<=j} psi_{t,k})^2`` over the
    episodes that reach decision ``j``.
    """

    #: doubles per component chunk of the estimate (4 MB): the components are independent, and
    #: chunks that stay in cache are faster than one pass over a large ``[R, n, T, P]``
    #: (the two compared: ``python -m bench.policy_gradient``)
    chunk_elements = 1 << 19

    def estimate(self, batch):
        # c_j = sum_{t<=j} psi_t is zero past an episode's end (the mask is a prefix of the T steps), so
        # sum_j c_j (d_j r_j - b_j) m_j = sum_j c_j d_j r_j - sum_j b_j c_j, and each component k
        # needs only its own column: computed in chunks of components
        m = batch.mask.unsqueeze(-1).to(batch.reward.dtype)  # [R, n, T, 1]
        dr = (batch.discount * batch.reward).unsqueeze(-1)   # [R, n, T, 1]
        psi = batch.fields["score"]                          # [R, n, T, P]
        R, n, T, P = psi.shape
        step = max(8, self.chunk_elements // max(1, R * n * T))   # narrower slices are strided and slow
        out = []
        for a in range(0, P, step):
            c = torch.cumsum(psi[..., a:a + step] * m, 2).mul_(m)       # [R, n, T, p]
            cc = c * c
            b = _ratio((cc * dr).sum(1), cc.sum(1))                      # [R, T, p]
            out.append(((c * dr).sum((1, 2)) - (b * c.sum(1)).sum(1)) / n)
        return torch.cat(out, -1) if out else psi.new_zeros(R, 0)


class ENAC(PolicyGradient):
    """Episodic Natural Actor-Critic (Peters & Schaal 2008; thesis §2.1): the natural gradient ``w``
    from the least-squares fit ``[sum_t psi_t, 1] [w; v] = J_i`` over the ``n`` episodes (the
    constant column is the variance-minimising baseline ``v``), solved with the pseudo-inverse.
    The step rule is applied to ``w`` (Euclidean adaptive step on the natural gradient, as
    MushroomRL does).  Like REINFORCE it needs only the summed scores (``summed_fields``)."""

    summed_fields = ("score",)

    def estimate(self, batch):
        s = self._summed_scores(batch)                        # [R, n, P]
        X = torch.cat([s, torch.ones_like(s[..., :1])], -1)  # [R, n, P + 1]
        wv = torch.linalg.pinv(X) @ batch.returns.unsqueeze(-1)
        return wv[..., :-1, 0]
