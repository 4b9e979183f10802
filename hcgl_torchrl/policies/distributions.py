"""Parameter distributions ``D_rho`` for black-box policy search (thesis §3.9), batched over runs.

A distribution holds, per run, a Gaussian over the policy parameters ``theta [P]``:

* :class:`DiagonalGaussianDistribution`: ``N(mu, diag(sigma^2))``, parameters ``rho = [mu, sigma]``
  (PGPE's parametrisation; ``sigma`` may turn negative under a gradient step, only ``sigma^2``
  matters);
* :class:`CholeskyGaussianDistribution`: ``N(mu, L L')``, ``rho = [mu, tril(L)]`` (row-major).

``fixed_variance=True`` keeps the (co)variance fixed: ``rho = mu`` only (PGPE's score, RWR's and
REPS's fits then move only the mean).

Shapes: ``sample(shape)`` gives ``theta [R, *shape, P]``; ``log_prob`` / ``grad_log_prob`` take
``theta [R, *S, P]`` (run-major) or flat ``[M, P]`` with ``runs [M]`` and return ``[R, *S]`` /
``[R, *S, n_params]``.  ``mle(theta [R, N, P], weights [R, N])`` is the weighted maximum-likelihood
fit used by RWR and REPS (returns the new ``rho [R, n_params]``; :meth:`set_params` applies it).

Scores (``z = theta - mu``): ``d/dmu = Sigma^-1 z``; ``d/dsigma_i = -1/sigma_i + z_i^2/sigma_i^3``;
``d/dL = tril(Sigma^-1 z z' Sigma^-1 L) - diag(1/L_ii)``.

Weighted fit, ``w_i >= 0``: ``mu = sum w_i theta_i / sum w_i``; ``Sigma = sum w_i z_i z_i' / Z`` with
``Z = sum w_i`` (maximum likelihood, the thesis's "weighted maximum likelihood estimate") or, with
``unbiased=True`` *(orig, MushroomRL)*, ``Z = sum w_i - sum w_i^2 / sum w_i``.
"""
from __future__ import annotations

import math

import torch
from torch import nn

from .base import FlatParameters, as_runs, flat_layout

__all__ = ["DiagonalGaussianDistribution", "CholeskyGaussianDistribution"]


class _GaussianDistribution(FlatParameters, nn.Module):
    diag = True

    def __init__(self, mu, n_runs=1, fixed_variance=False, unbiased=False, seed=None, dtype=torch.float64):
        super().__init__()
        mu = torch.as_tensor(mu, dtype=dtype)
        self.n_runs, self.dtype, self.dim = int(n_runs), dtype, int(mu.shape[-1])
        self.fixed_variance, self.unbiased = bool(fixed_variance), bool(unbiased)
        self.mu = nn.Parameter(as_runs(mu, self.n_runs, (self.dim,), dtype, "mu"), requires_grad=False)
        self.generator = torch.Generator()
        self.generator.manual_seed(int(torch.randint(0, 2**62, ()).item()) if seed is None else int(seed))

    # ------------------------------------------------------------------ per-row moments
    def _scale_rows(self, r):  # std [N, P] (diag) or L [N, P, P]
        raise NotImplementedError

    def mean(self) -> torch.Tensor:
        return self.mu.detach().clone()

    @torch.no_grad()
    def sample(self, shape=()) -> torch.Tensor:
        """``theta [R, *shape, P]`` (``shape`` a tuple or an int ``n``) from the own generator."""
        shape = (shape,) if isinstance(shape, int) else tuple(shape)
        n = math.prod(shape)
        r = torch.arange(self.n_runs, device=self.mu.device).repeat_interleave(n)
        eps = torch.randn(r.shape[0], self.dim, generator=self.generator, dtype=self.dtype,
                          device=self.generator.device)
        s = self._scale_rows(r)
        theta = self.mu[r] + (s * eps if self.diag else (s @ eps.unsqueeze(-1)).squeeze(-1))
        return theta.reshape(self.n_runs, *shape, self.dim)

    def log_prob(self, theta, runs=None) -> torch.Tensor:
        t, r, unflat = flat_layout(theta, runs, self.n_runs, type(self).__name__)
        z = t.to(self.dtype) - self.mu[r]
        s = self._scale_rows(r)
        if self.diag:
            y, logdet = z / s, s.abs().log().sum(-1)
        else:
            y = torch.linalg.solve_triangular(s, z.unsqueeze(-1), upper=False).squeeze(-1)
            logdet = torch.diagonal(s, dim1=-2, dim2=-1).abs().log().sum(-1)
        return unflat(-0.5 * (y * y).sum(-1) - logdet - 0.5 * self.dim * math.log(2 * math.pi))

    def grad_log_prob(self, theta, runs=None) -> torch.Tensor:
        t, r, unflat = flat_layout(theta, runs, self.n_runs, type(self).__name__)
        z = t.to(self.dtype) - self.mu[r]
        s = self._scale_rows(r)
        sz = z / (s * s) if self.diag else torch.cholesky_solve(z.unsqueeze(-1), s).squeeze(-1)
        if self.fixed_variance:
            return unflat(sz)
        return unflat(torch.cat([sz, self._grad_scale(z, s, sz)], -1))

    # ------------------------------------------------------------------ weighted fit
    def _moments(self, theta, weights):
        theta, w = theta.to(self.dtype), weights.to(self.dtype)
        sw = w.sum(-1, keepdim=True)                                       # [R, 1]
        mu = (w.unsqueeze(-1) * theta).sum(-2) / sw
        z = theta - mu.unsqueeze(-2)
        Z = sw - (w * w).sum(-1, keepdim=True) / sw if self.unbiased else sw
        return mu, z, w, Z

    def mle(self, theta: torch.Tensor, weights: torch.Tensor) -> torch.Tensor:
        """Weighted maximum-likelihood ``rho [R, n_params]`` from ``theta [R, N, P]``, ``weights [R, N]``."""
        if theta.ndim != 3 or theta.shape[0] != self.n_runs or theta.shape[-1] != self.dim \
                or weights.shape != theta.shape[:2]:
            raise ValueError(f"{type(self).__name__}.mle: expected theta [R={self.n_runs}, N, P={self.dim}] and "
                             f"weights [R, N]; got {list(theta.shape)} and {list(weights.shape)}")
        mu, z, w, Z = self._moments(theta, weights)
        if self.fixed_variance:
            return mu
        return torch.cat([mu, self._fit_scale(z, w, Z)], -1)


class DiagonalGaussianDistribution(_GaussianDistribution):
    """``N(mu, diag(sigma^2))`` per run; ``mu`` ``[P]`` or ``[R, P]``, ``std`` scalar / ``[P]`` / ``[R, P]``."""

    def __init__(self, mu, std, *, n_runs=1, fixed_variance=False, unbiased=False, seed=None, dtype=torch.float64):
        super().__init__(mu, n_runs, fixed_variance, unbiased, seed, dtype)
        self.sigma = nn.Parameter(as_runs(std, self.n_runs, (self.dim,), dtype, "std"), requires_grad=False)
        self._param_names = ("mu",) if self.fixed_variance else ("mu", "sigma")

    def std(self) -> torch.Tensor:
        return self.sigma.detach().abs()

    def _scale_rows(self, r):
        return self.sigma[r]

    def _grad_scale(self, z, s, sz):
        return -1.0 / s + z * z / s ** 3

    def _fit_scale(self, z, w, Z):
        return ((w.unsqueeze(-1) * z * z).sum(-2) / Z).sqrt()


class CholeskyGaussianDistribution(_GaussianDistribution):
    """``N(mu, L L')`` per run; ``cov`` ``[P, P]`` or ``[R, P, P]`` (identity by default)."""

    diag = False

    def __init__(self, mu, cov=None, *, n_runs=1, fixed_variance=False, unbiased=False, seed=None,
                 dtype=torch.float64, jitter: float = 1e-12):
        super().__init__(mu, n_runs, fixed_variance, unbiased, seed, dtype)
        P = self.dim
        c = as_runs(torch.eye(P) if cov is None else cov, self.n_runs, (P, P), dtype, "cov")
        self.register_buffer("_tril", torch.tril_indices(P, P), persistent=False)
        self.jitter = float(jitter)
        L = self._chol(c)
        if bool(torch.isnan(L).any()):
            raise ValueError(f"{type(self).__name__}: cov must be symmetric positive definite")
        self.L_entries = nn.Parameter(L[:, self._tril[0], self._tril[1]], requires_grad=False)
        self._param_names = ("mu",) if self.fixed_variance else ("mu", "L_entries")

    def _chol(self, cov):
        """Cholesky factor; adds ``jitter * (mean diagonal) * I`` (growing) where ``cov`` is singular,
        NaN where even that fails (a learner then refuses the update)."""
        L, info = torch.linalg.cholesky_ex(cov)
        scale = torch.diagonal(cov, dim1=-2, dim2=-1).mean(-1).clamp_min(1e-300)
        eye = torch.eye(self.dim, dtype=cov.dtype)
        j = self.jitter
        while bool((info != 0).any()) and j < 1.0:
            bad = (info != 0).reshape(-1, 1, 1)
            L2, info2 = torch.linalg.cholesky_ex(cov + j * scale.reshape(-1, 1, 1) * eye)
            L = torch.where(bad, L2, L)
            info = torch.where(info != 0, info2, info)
            j *= 100.0
        return torch.where((info != 0).reshape(-1, 1, 1), torch.full_like(L, float("nan")), L)

    def chol(self) -> torch.Tensor:
        L = self.L_entries.new_zeros(self.n_runs, self.dim, self.dim)
        L[:, self._tril[0], self._tril[1]] = self.L_entries
        return L

    def cov(self) -> torch.Tensor:
        L = self.chol()
        return L @ L.transpose(-1, -2)

    def std(self) -> torch.Tensor:
        return torch.diagonal(self.cov(), dim1=-2, dim2=-1).sqrt()

    def _scale_rows(self, r):
        return self.chol()[r]

    def _grad_scale(self, z, L, sz):
        g = sz.unsqueeze(-1) * (L.transpose(-1, -2) @ sz.unsqueeze(-1)).transpose(-1, -2)
        g = g - torch.diag_embed(1.0 / torch.diagonal(L, dim1=-2, dim2=-1))
        return g[:, self._tril[0], self._tril[1]]

    def _fit_scale(self, z, w, Z):
        cov = torch.einsum("rn,rni,rnj->rij", w, z, z) / Z.unsqueeze(-1)
        return self._chol(cov)[:, self._tril[0], self._tril[1]]
