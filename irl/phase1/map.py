"""MAP distribution matching by block coordinate ascent (thesis §5.2.2, Algorithm 2, Property 1).

Model: ``u_t ~ N(Psi_t theta_i, Sigma)`` per trajectory, ``theta_i ~ N(mu, Lambda^-1)`` and a
Normal-Wishart prior ``mu | Lambda ~ N(mu_0, (kappa_0 Lambda)^-1)``, ``Lambda ~ W(W_0, nu_0)``.  The
log posterior (eq. 5.1) is multi-convex; each block has a closed-form maximiser:

* ``theta_i = (A_i + Lambda)^-1 (b_i + Lambda mu)`` (the thesis's ``theta_MAP``; ``A_i``, ``b_i`` as
  in :mod:`.mle`), all trajectories at once;
* ``mu = (kappa_0 mu_0 + sum_i theta_i) / (kappa_0 + N)`` (Gaussian MAP mean);
* ``Lambda^-1 = (W_0^-1 + S + kappa_0 (mu - mu_0)(mu - mu_0)') / (N + nu_0 - P)`` with
  ``S = sum_i (theta_i - mu)(theta_i - mu)'`` (Wishart MAP precision given the mean).

The first two are taken together, as one exact maximisation over ``(theta, mu)`` given ``Lambda``:
substituting ``theta_i`` into the mean's equation gives
``(kappa_0 I + sum_i B_i A_i) mu = kappa_0 mu_0 + sum_i B_i b_i`` with ``B_i = (A_i + Lambda)^-1``.
Alternating ``theta_i`` and ``mu`` separately (Algorithm 2 read literally) closes only a fraction
of about ``A_i / Lambda`` of the gap to the mode per iteration; when the prior precision outweighs
each trajectory's information (noisy or weakly excited experts) that is thousands of iterations,
and a capped run returns parameters far from the mode.  The joint step needs a handful.

Iterations start from the prior's mode and stop when the log posterior rises by less than
``tol * max(1, |log posterior|)``; it never decreases (block coordinate ascent).

Parametrisation of the prior (:class:`NormalWishartPrior`): ``cov`` is the prior's mode of the
experts' covariance ``Lambda^-1``, so ``W_0^-1 = (nu_0 - P) cov`` and the covariance update is the
weighted average ``((nu_0 - P) cov + S + ...) / ((nu_0 - P) + N)``: ``nu_0 - P`` and ``kappa_0``
count how many pseudo-trajectories the prior is worth.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import torch

from ..errors import DemonstrationError
from .mle import normal_equations

__all__ = ["NormalWishartPrior", "MAPResult", "map_params"]


@dataclass
class NormalWishartPrior:
    """``mean [P]`` (``mu_0``), ``kappa`` (``kappa_0 > 0``), ``dof`` (``nu_0 > P``; ``None``: ``P + 2``
    *(orig)*), ``cov [P, P]`` or a scalar variance (the prior's mode of the experts' covariance)."""

    mean: torch.Tensor | float = 0.0
    kappa: float = 1e-3
    dof: float | None = None
    cov: torch.Tensor | float = 1e-3

    def resolved(self, P: int):
        mu0 = torch.as_tensor(self.mean, dtype=torch.float64).expand(P).clone()
        c = torch.as_tensor(self.cov, dtype=torch.float64)
        C0 = c * torch.eye(P, dtype=torch.float64) if c.ndim == 0 else c.clone()
        nu0 = float(P + 2 if self.dof is None else self.dof)
        if C0.shape != (P, P):
            raise ValueError(f"NormalWishartPrior.cov must be a variance or [{P}, {P}], got {list(C0.shape)}")
        if not self.kappa > 0 or not nu0 > P:
            raise ValueError(f"NormalWishartPrior: need kappa > 0 and dof > P = {P}; got kappa={self.kappa}, "
                             f"dof={nu0}")
        if bool((torch.linalg.eigvalsh(C0) <= 0).any()):
            raise ValueError("NormalWishartPrior.cov must be positive definite")
        return mu0, float(self.kappa), nu0, C0


@dataclass
class MAPResult:
    theta: torch.Tensor          # [..., N, P]
    mean: torch.Tensor           # [..., P]
    cov: torch.Tensor            # [..., P, P]
    log_posterior: list = field(default_factory=list)   # per iteration, [...] tensors
    n_iter: int = 0
    converged: bool = False


def _log_posterior(theta, mu, prec, A, b, c, mu0, kappa, nu0, W0inv):
    P = theta.shape[-1]
    N = theta.shape[-2]
    logdet = torch.linalg.slogdet(prec)[1]
    lik = -0.5 * (torch.einsum("...np,...npq,...nq->...n", theta, A, theta) - 2 * (b * theta).sum(-1) + c).sum(-1)
    z = theta - mu.unsqueeze(-2)
    lp_theta = 0.5 * N * logdet - 0.5 * torch.einsum("...np,...pq,...nq->...", z, prec, z)
    d = mu - mu0
    lp_mu = 0.5 * logdet - 0.5 * kappa * torch.einsum("...p,...pq,...q->...", d, prec, d)
    lp_lam = 0.5 * (nu0 - P - 1) * logdet - 0.5 * (W0inv * prec).sum((-1, -2))
    return lik + lp_theta + lp_mu + lp_lam - 0.5 * N * P * math.log(2 * math.pi)


def map_params(model, demos, action_std, prior: NormalWishartPrior | None = None, max_iter: int = 200,
               tol: float = 1e-10, *, terms=None) -> MAPResult:
    """Algorithm 2 for every trajectory of ``demos`` (leading batch dimensions are independent
    problems).  ``action_std``: the experts' action noise assumed by the likelihood (scalar,
    ``[d_u]`` or a covariance); a noiseless expert has no MAP (the likelihood is degenerate).  ``terms``:
    the ``normal_equations(model, demos, action_std)`` already computed, if any."""
    prior = prior or NormalWishartPrior()
    A, b, c = normal_equations(model, demos, action_std) if terms is None else terms
    N, P = A.shape[-3], A.shape[-1]
    mu0, kappa, nu0, C0 = prior.resolved(P)
    if N + nu0 - P <= 0:
        raise DemonstrationError(f"MAP with {N} trajectories needs N + dof > P = {P}; raise the prior's dof")
    W0inv = (nu0 - P) * C0
    batch = A.shape[:-3]
    mu = mu0.expand(*batch, P).clone()
    cov = C0.expand(*batch, P, P).clone()
    eye = torch.eye(P, dtype=A.dtype)
    history, prev, converged, it = [], None, False, 0
    for it in range(1, max_iter + 1):
        # (theta, mu) given Lambda, jointly: B_i = (A_i + Lambda)^-1, (kappa I + sum_i B_i A_i) mu =
        # kappa mu_0 + sum_i B_i b_i, then theta_i = B_i (b_i + Lambda mu) = B_i b_i + (I - B_i A_i) mu
        L = torch.linalg.cholesky(A + torch.linalg.inv(cov).unsqueeze(-3))
        BA = torch.cholesky_solve(A, L)                                               # [..., N, P, P]
        Bb = torch.cholesky_solve(b.unsqueeze(-1), L).squeeze(-1)                     # [..., N, P]
        G = kappa * eye + BA.sum(-3)
        mu = torch.linalg.solve(G, (kappa * mu0 + Bb.sum(-2)).unsqueeze(-1)).squeeze(-1)
        theta = Bb + mu.unsqueeze(-2) - (BA @ mu.unsqueeze(-2).unsqueeze(-1)).squeeze(-1)
        z = theta - mu.unsqueeze(-2)
        d = (mu - mu0).unsqueeze(-1)
        cov = (W0inv + z.transpose(-1, -2) @ z + kappa * d @ d.transpose(-1, -2)) / (N + nu0 - P)
        cov = 0.5 * (cov + cov.transpose(-1, -2))
        lp = _log_posterior(theta, mu, torch.linalg.inv(cov), A, b, c, mu0, kappa, nu0, W0inv)
        history.append(lp)
        if prev is not None and bool(((lp - prev).abs() <= tol * lp.abs().clamp_min(1.0)).all()):
            converged = True
            break
        prev = lp
    return MAPResult(theta, mu, cov, history, it, converged)
