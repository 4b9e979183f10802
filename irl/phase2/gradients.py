"""The gradient (and Hessian) of the expected return as linear functions of the reward weights.

With a linear reward, every estimator below is linear in ``omega`` (baselines included), so it is a
matrix computed once: ``grad J(omega) = M omega`` with ``M [..., P, K]``, and the PGPE Hessian
``H(omega) = sum_k omega_k H_k`` with ``H [..., K, P, P]``.  Leading dimensions are independent
problems.  Notation: ``N`` trajectories, ``Phi_i [K]`` their discounted feature returns, ``s_i``
scores.

**PGPE** (SOME-IRL, thesis eq. 5.3, fixed variance §5.4.1): ``s_i = grad_mu log N(theta_i | mu, Sigma)
= Sigma^-1 (theta_i - mu)`` and ``M = 1/N sum_i s_i (Phi_i - b)'``.  Baselines (``baseline=``):

* ``"optimal"`` (default): the variance-minimising PGPE baseline of each feature (Zhao et al. 2011,
  the thesis's ref. [26]), ``b_k = sum_i ||s_i||^2 Phi_ik / sum_i ||s_i||^2``; it depends on the
  scores only through their norms, so it keeps Property 2 exact (see :mod:`irl.phase1.pca`);
* ``"component"``: one baseline per gradient component and feature,
  ``b_pk = sum_i s_ip^2 Phi_ik / sum_i s_ip^2`` (what :class:`hcgl_torchrl.learners.PGPE` uses for
  a scalar return);
* ``"none"``.

**PGPE Hessian** (eq. 5.5, mean only): ``G_i = s_i s_i' + grad^2 log p = s_i s_i' - Sigma^-1`` and
``H_k = 1/N sum_i G_i (Phi_ik - b^H_k)`` with ``b^H_k = sum_i ||G_i||_F^2 Phi_ik / sum_i ||G_i||_F^2``
(``"optimal"``), per entry ``b^H_pqk`` (``"component"``, *orig* ReLe) or none.

**GPOMDP** (GIRL, step-based, thesis §3.12): with ``c_tp = sum_{j<=t} psi_jp`` the cumulative step
scores and ``d_tk = gamma^t phi_tk``, ``M_pk = 1/N sum_i sum_t c_itp (d_itk - b_tpk)``,
``b_tpk = sum_i c_itp^2 d_itk / sum_i c_itp^2`` over the trajectories that reach step ``t``
(exactly :class:`hcgl_torchrl.learners.GPOMDP` applied to each feature as the reward).
**REINFORCE**: ``M_pk = 1/N sum_i S_ip (Phi_ik - b_pk)``, ``S_i = sum_t psi_t``,
``b_pk = sum_i S_ip^2 Phi_ik / sum_i S_ip^2`` (:class:`hcgl_torchrl.learners.REINFORCE`).
"""
from __future__ import annotations

import torch

__all__ = ["BASELINES", "gaussian_score", "pgpe_gradient", "pgpe_hessian", "GPOMDPAccumulator",
           "gpomdp_gradient", "reinforce_matrix", "reinforce_gradient"]

BASELINES = ("optimal", "component", "none")


def _check_baseline(baseline: str) -> None:
    if baseline not in BASELINES:
        raise ValueError(f"baseline must be one of {BASELINES}, got {baseline!r}")


def _ratio(num, den):
    tiny = torch.finfo(den.dtype).tiny
    return torch.where(den > 0, num / den.clamp_min(tiny), torch.zeros_like(num))


def gaussian_score(theta: torch.Tensor, mean: torch.Tensor, cov: torch.Tensor) -> torch.Tensor:
    """``Sigma^-1 (theta_i - mu)`` ``[..., N, P]`` (``mean [..., P]``, ``cov [..., P, P]``)."""
    z = theta - mean.unsqueeze(-2)
    L = torch.linalg.cholesky(cov)
    return torch.cholesky_solve(z.transpose(-1, -2), L).transpose(-1, -2)


def pgpe_gradient(scores: torch.Tensor, Phi: torch.Tensor, baseline: str = "optimal") -> torch.Tensor:
    """``M [..., P, K]``: ``grad_mu J(omega) = M omega`` (eq. 5.3 with the chosen baseline)."""
    _check_baseline(baseline)
    N = scores.shape[-2]
    raw = torch.einsum("...np,...nk->...pk", scores, Phi)
    if baseline == "none":
        return raw / N
    if baseline == "optimal":
        w = (scores * scores).sum(-1)                                            # [..., N]
        b = _ratio(torch.einsum("...n,...nk->...k", w, Phi), w.sum(-1, keepdim=True))
        return (raw - scores.sum(-2).unsqueeze(-1) * b.unsqueeze(-2)) / N
    w = scores * scores                                                          # [..., N, P]
    B = _ratio(torch.einsum("...np,...nk->...pk", w, Phi), w.sum(-2).unsqueeze(-1))
    return (raw - scores.sum(-2).unsqueeze(-1) * B) / N


def pgpe_hessian(scores: torch.Tensor, precision: torch.Tensor, Phi: torch.Tensor,
                 baseline: str = "optimal") -> torch.Tensor:
    """``H [..., K, P, P]``: ``Hess_mu J(omega) = sum_k omega_k H_k`` (eq. 5.5, mean only)."""
    _check_baseline(baseline)
    N = scores.shape[-2]
    G = scores.unsqueeze(-1) * scores.unsqueeze(-2) - precision.unsqueeze(-3)     # [..., N, P, P]
    raw = torch.einsum("...npq,...nk->...kpq", G, Phi)
    if baseline == "none":
        return raw / N
    Gsum = G.sum(-3).unsqueeze(-3)                                               # [..., 1, P, P]
    if baseline == "optimal":
        w = (G * G).sum((-1, -2))
        b = _ratio(torch.einsum("...n,...nk->...k", w, Phi), w.sum(-1, keepdim=True))
        return (raw - b[..., :, None, None] * Gsum) / N
    w = G * G
    B = _ratio(torch.einsum("...npq,...nk->...kpq", w, Phi), w.sum(-3).unsqueeze(-3))
    return (raw - B * Gsum) / N


class GPOMDPAccumulator:
    """GPOMDP's ``M`` accumulated over time chunks (memory ``[..., N, chunk, *]`` instead of ``[..., N, T, *]``):
    ``add(psi [..., N, c, P], phi [..., N, c, K], mask [..., N, c])`` for consecutive chunks starting at
    step 0, then :meth:`matrix`.  The baseline of step ``t`` only needs step ``t``'s data, so chunking
    gives the same result as one pass."""

    def __init__(self, gamma: float, baseline: bool = True):
        self.gamma, self.baseline = float(gamma), bool(baseline)
        self.t, self.carry, self.acc, self.N = 0, None, None, None

    def add(self, psi: torch.Tensor, phi: torch.Tensor, mask: torch.Tensor) -> None:
        m = mask.unsqueeze(-1).to(psi.dtype)
        c = torch.cumsum(psi * m, -2)
        if self.carry is not None:
            c = c + self.carry.unsqueeze(-2)
        self.carry = c[..., -1, :]
        c = c * m
        n = phi.shape[-2]
        d = phi * m * (self.gamma ** torch.arange(self.t, self.t + n, dtype=phi.dtype)).unsqueeze(-1)
        contrib = torch.einsum("...ntp,...ntk->...pk", c, d)
        if self.baseline:
            c2 = c * c
            b = _ratio(torch.einsum("...ntp,...ntk->...tpk", c2, d), c2.sum(-3).unsqueeze(-1))  # [..., c, P, K]
            contrib = contrib - torch.einsum("...ntp,...tpk->...pk", c, b)
        self.acc = contrib if self.acc is None else self.acc + contrib
        self.t += n
        self.N = psi.shape[-3]

    def matrix(self) -> torch.Tensor:
        if self.acc is None:
            raise ValueError("GPOMDPAccumulator: no data added")
        return self.acc / self.N


def gpomdp_gradient(step_scores: torch.Tensor, step_feats: torch.Tensor, mask: torch.Tensor, gamma: float,
                    baseline: bool = True, chunk: int | None = None) -> torch.Tensor:
    """``M [..., P, K]`` of GPOMDP from ``psi [..., N, T, P]``, ``phi [..., N, T, K]``, ``mask [..., N, T]``
    (``chunk`` steps at a time; all at once by default)."""
    acc = GPOMDPAccumulator(gamma, baseline)
    T = step_scores.shape[-2]
    c = T if chunk is None else max(int(chunk), 1)
    for t0 in range(0, T, c):
        acc.add(step_scores[..., t0:t0 + c, :], step_feats[..., t0:t0 + c, :], mask[..., t0:t0 + c])
    return acc.matrix()


def reinforce_matrix(S: torch.Tensor, Phi: torch.Tensor, baseline: bool = True) -> torch.Tensor:
    """REINFORCE's ``M [..., P, K]`` from the summed scores ``S [..., N, P]`` and returns ``Phi [..., N, K]``."""
    N = S.shape[-2]
    raw = torch.einsum("...np,...nk->...pk", S, Phi)
    if not baseline:
        return raw / N
    w = S * S
    B = _ratio(torch.einsum("...np,...nk->...pk", w, Phi), w.sum(-2).unsqueeze(-1))
    return (raw - S.sum(-2).unsqueeze(-1) * B) / N


def reinforce_gradient(step_scores: torch.Tensor, step_feats: torch.Tensor, mask: torch.Tensor, gamma: float,
                       baseline: bool = True) -> torch.Tensor:
    """``M [..., P, K]`` of REINFORCE (component-wise baseline) from per-step scores and features."""
    m = mask.unsqueeze(-1).to(step_scores.dtype)
    T = step_feats.shape[-2]
    Phi = torch.einsum("...ntk,t->...nk", step_feats * m, float(gamma) ** torch.arange(T, dtype=step_feats.dtype))
    return reinforce_matrix((step_scores * m).sum(-2), Phi, baseline)
