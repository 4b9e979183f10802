"""Per-trajectory maximum likelihood of linear-Gaussian policy parameters (thesis §5.2.1).

For ``u_t ~ N(Psi(x_t) theta, Sigma)`` the log likelihood of trajectory ``i`` is
``-1/2 sum_t (Psi_t theta - u_t)' Sigma^-1 (Psi_t theta - u_t) + k``; its maximiser is

    theta_i = A_i^-1 b_i,   A_i = sum_t Psi_t' Sigma^-1 Psi_t,   b_i = sum_t Psi_t' Sigma^-1 u_t

(the thesis's equation with ``phi(x_t) = Psi_t'``), computed for all trajectories at once.  The
distribution is then fitted "in the canonical way": the sample mean and (maximum-likelihood)
covariance of the ``theta_i`` (:func:`fit_gaussian`).
"""
from __future__ import annotations

import torch

from ..errors import DemonstrationError
from ..models import LinearFeatureModel, action_precision

__all__ = ["SINGULAR", "normal_equations", "rank_deficient", "mle_params", "fit_gaussian"]

SINGULAR = ("raise", "pinv")


def normal_equations(model, demos, action_std=1.0):
    """``(A [..., N, P, P], b [..., N, P], c [..., N])`` summed over each trajectory's valid steps
    (``c = sum_t u' Sigma^-1 u``, for log likelihoods).  ``action_std``: scalar, ``[d_u]`` or a
    covariance ``[d_u, d_u]``.

    For a :class:`~irl.models.LinearFeatureModel` (``Psi_t = f_t' (x) I``, ``theta`` index
    ``f * d_u + k``) the sums factor as ``A = (sum_t f_t f_t') (x) Sigma^-1`` and
    ``b = vec(sum_t f_t (Sigma^-1 u_t)')``, which never builds the ``[..., T, d_u, P]`` design tensor
    (``d_u^2`` times fewer products: what makes rich polynomial policy models cheap)."""
    model.check(demos)
    prec = action_precision(action_std, model.action_dim)
    u = demos.action * demos.mask.unsqueeze(-1)
    c = torch.einsum("...tu,uv,...tv->...", u, prec, u)
    if isinstance(model, LinearFeatureModel):
        f = model.phi(demos.observation) * demos.mask.unsqueeze(-1)                   # [..., N, T, F]
        FF = f.transpose(-1, -2) @ f
        lead, P = FF.shape[:-2], model.n_params
        A = torch.einsum("...fg,uv->...fugv", FF, prec).reshape(*lead, P, P)
        b = (f.transpose(-1, -2) @ (u @ prec)).reshape(*lead, P)
        return A, b, c
    psi = model.design(demos.observation) * demos.mask[..., None, None]            # [..., N, T, U, P]
    A = torch.einsum("...tup,uv,...tvq->...pq", psi, prec, psi)
    b = torch.einsum("...tup,uv,...tv->...p", psi, prec, u)
    return A, b, c


def rank_deficient(A: torch.Tensor, rank_tol: float = 1e-10) -> torch.Tensor:
    """``[..., N]`` bool: the trajectories whose ``A_i`` has an eigenvalue at most ``rank_tol`` times
    its largest (their steps do not determine every parameter)."""
    ev = torch.linalg.eigvalsh(A)                                                    # ascending
    return ev[..., 0] <= rank_tol * ev[..., -1].clamp_min(torch.finfo(ev.dtype).tiny)


def mle_params(model, demos, action_std=1.0, rank_tol: float = 1e-10, singular: str = "raise", *,
               terms=None) -> torch.Tensor:
    """``theta_i`` for every trajectory, ``[..., N, P]`` (the MLE does not depend on a scalar std).

    A trajectory whose steps do not determine all ``P`` parameters (``A_i`` singular: too few or
    collinear states, e.g. a polynomial policy model on geometrically decaying LQR states) raises a
    :class:`~irl.errors.DemonstrationError` naming it with ``singular="raise"``.  With
    ``singular="pinv"`` every trajectory gets the minimum-norm maximiser ``A_i^+ b_i`` instead
    (eigenvalues below ``rank_tol`` times the largest count as zero, so a well-posed ``A_i`` gives its
    ``A_i^-1 b_i``): the least-squares answer of a solver that does not stop on a singular system.
    ``terms``: the ``normal_equations(model, demos, action_std)`` already computed, if any."""
    if singular not in SINGULAR:
        raise ValueError(f"mle_params: singular must be one of {SINGULAR}, got {singular!r}")
    A, b, _ = normal_equations(model, demos, action_std) if terms is None else terms
    if singular == "pinv":
        return (torch.linalg.pinv(A, rtol=rank_tol, hermitian=True) @ b.unsqueeze(-1)).squeeze(-1)
    bad = rank_deficient(A, rank_tol)
    if bool(bad.any()):
        j = int(bad.reshape(-1).nonzero()[0, 0])
        e = torch.linalg.eigvalsh(A.reshape(-1, *A.shape[-2:])[j])
        rank = int((e > rank_tol * e[-1]).sum())
        raise DemonstrationError(
            f"trajectory {j % bad.shape[-1]} of {demos.source}: its {int(demos.lengths.reshape(-1)[j])} steps do "
            f"not determine the {model.n_params} policy parameters (the state features are collinear: rank "
            f"{rank} < {model.n_params}); use fewer policy features, longer trajectories, MAP (the prior makes "
            f"the fit well posed), or the minimum-norm fit mle_params(..., singular='pinv')")
    L = torch.linalg.cholesky(A)
    return torch.cholesky_solve(b.unsqueeze(-1), L).squeeze(-1)


def fit_gaussian(theta: torch.Tensor, min_var: float = 0.0):
    """Sample mean ``[..., P]`` and maximum-likelihood covariance ``[..., P, P]`` (``1/N``) of
    ``theta [..., N, P]``.  Needs more trajectories than parameters (``N > P``) and a non-singular
    spread; otherwise a :class:`~irl.errors.DemonstrationError` says what to change."""
    N, P = theta.shape[-2], theta.shape[-1]
    if N <= P:
        raise DemonstrationError(
            f"{N} trajectories for {P} policy parameters: estimating the experts' distribution needs more "
            f"trajectories than parameters (N > P); record more trajectories, use fewer policy features, or "
            f"project the parameters with PCA (irl.phase1.PCA)")
    mu = theta.mean(-2)
    z = theta - mu.unsqueeze(-2)
    cov = z.transpose(-1, -2) @ z / N
    if min_var > 0:
        cov = cov + min_var * torch.eye(P, dtype=cov.dtype)
    ev = torch.linalg.eigvalsh(cov)
    if bool((ev[..., 0] <= 1e-12 * ev[..., -1].clamp_min(1e-300)).any()):
        raise DemonstrationError(
            f"the {N} estimated parameter vectors span fewer than {P} dimensions (the experts' covariance is "
            f"singular): some policy parameters never vary across experts; project with PCA "
            f"(irl.phase1.PCA) or drop those policy features")
    return mu, cov
