"""PCA of the estimated policy parameters (thesis §5.2.3, Property 2).

An over-expressive policy model gives parameters that barely vary across experts; their tiny
variances make the score ``Sigma^-1 (theta - mu)`` and the SOME-IRL gradient noisy.  PCA keeps the
``q`` directions of largest spread: ``z = V_q' (theta - m)`` (optionally whitened, ``z / sqrt(lambda)``),
and phase 2 runs on ``z`` with the Gaussian ``N(0, diag(lambda_q))`` (``N(0, I)`` when whitened).

Property 2 (SOME-IRL is invariant to affine reparametrisations of a Gaussian ``p(theta|rho)``) holds
exactly here with ``whiten=True``: for ``theta' = K theta + c`` (``K`` invertible) the whitened
coordinates differ by an orthogonal matrix, ``z' = Q z``, so the scores rotate, the optimal
baseline (which depends on ``||score||``) is unchanged, ``G' = Q G`` and the objective
``omega' G'G omega`` is the same function of ``omega``.  Without whitening only rigid motions
(``K`` orthogonal) leave it unchanged.
"""
from __future__ import annotations

import torch

from ..errors import DemonstrationError

__all__ = ["PCA"]


class PCA:
    """``n_components``: an int ``q``, a fraction in ``(0, 1)`` of the variance to keep, or ``None``
    (every direction whose variance exceeds ``rel_tol`` times the largest)."""

    def __init__(self, n_components: int | float | None = None, whiten: bool = True, rel_tol: float = 1e-9):
        if isinstance(n_components, float) and not 0.0 < n_components < 1.0:
            raise ValueError(f"PCA: a fractional n_components must be in (0, 1), got {n_components}")
        if isinstance(n_components, int) and n_components < 1:
            raise ValueError(f"PCA: n_components must be >= 1, got {n_components}")
        self.n_components, self.whiten, self.rel_tol = n_components, bool(whiten), float(rel_tol)

    def fit(self, theta: torch.Tensor) -> "PCA":
        """Fit on ``theta [N, P]``."""
        if theta.ndim != 2:
            raise ValueError(f"PCA.fit: theta must be [N, P], got {list(theta.shape)}")
        N, P = theta.shape
        if N < 2:
            raise DemonstrationError(f"PCA needs at least 2 trajectories, got {N}")
        self.center = theta.mean(0)
        z = theta - self.center
        lam, V = torch.linalg.eigh(z.T @ z / N)
        lam, V = lam.flip(0), V.flip(1)                               # descending
        keep = int((lam > self.rel_tol * lam[0].clamp_min(1e-300)).sum())
        if isinstance(self.n_components, int):
            if self.n_components > keep:
                raise DemonstrationError(f"PCA: asked for {self.n_components} components but the {N} parameter "
                                         f"vectors span only {keep} direction(s); ask for at most {keep}")
            q = self.n_components
        elif isinstance(self.n_components, float):
            frac = torch.cumsum(lam, 0) / lam.sum()
            q = min(int((frac < self.n_components).sum()) + 1, keep)
        else:
            q = keep
        # a deterministic sign for each direction (largest entry positive)
        V = V[:, :q]
        sign = torch.sign(V.gather(0, V.abs().argmax(0, keepdim=True)))
        self.components, self.variances = V * sign, lam[:q]
        self.explained = float(lam[:q].sum() / lam.sum())
        return self

    @property
    def n_kept(self) -> int:
        return int(self.variances.numel())

    def transform(self, theta: torch.Tensor) -> torch.Tensor:
        z = (theta - self.center) @ self.components
        return z / self.variances.sqrt() if self.whiten else z

    def fit_transform(self, theta: torch.Tensor) -> torch.Tensor:
        return self.fit(theta).transform(theta)

    def distribution(self):
        """``(mean [q], cov [q, q])`` of the projected parameters."""
        q = self.n_kept
        cov = torch.eye(q, dtype=torch.float64) if self.whiten else torch.diag(self.variances)
        return torch.zeros(q, dtype=torch.float64), cov
