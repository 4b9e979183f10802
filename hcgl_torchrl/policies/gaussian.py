"""Gaussian policies ``pi_theta(u|x) = N(mu_theta(x), Sigma_theta(x))`` (thesis §3.7), batched over runs.

The mean is linear in the features, ``mu(x) = W' phi(x)`` with ``W [R, n_features, out_dim]``; the
covariance parametrisations are the five of thesis §3.7:

========================== ======================================= =======================
class                      covariance                              parameters (in order)
========================== ======================================= =======================
``GaussianPolicy``         fixed (``std`` vector or ``cov`` matrix) ``W``
``DiagonalGaussianPolicy`` ``diag(sigma^2)``, ``sigma [R, k]``      ``W, sigma``
``StateStdGaussianPolicy`` ``diag(sigma(x)^2)``, ``sigma = V' psi(x)`` ``W, V``
``LogStdGaussianPolicy``   ``diag(exp(2 s))``, ``s = log sigma``    ``W, s``
``CholeskyGaussianPolicy`` ``L L'``, ``L`` lower triangular         ``W, tril(L)`` (row-major)
``ConstantGaussianPolicy`` fixed diagonal; mean ``mu [R, k]``, no state ``mu``
========================== ======================================= =======================

Closed-form scores, with ``z = u - mu(x)``:
``d/dW = phi(x) (Sigma^-1 z)'``; ``d/d sigma_i = -1/sigma_i + z_i^2/sigma_i^3``;
``d/ds_i = z_i^2/sigma_i^2 - 1``; ``d/dL = tril(Sigma^-1 z z' Sigma^-1 L) - diag(1/L_ii)``.
As the thesis notes, a learned ``sigma`` may become negative; only ``sigma^2`` matters.
"""
from __future__ import annotations

import math
from typing import Callable

import torch

from .base import StochasticPolicy, as_runs, per_run_linear

__all__ = ["GaussianPolicy", "DiagonalGaussianPolicy", "StateStdGaussianPolicy", "LogStdGaussianPolicy",
           "CholeskyGaussianPolicy", "ConstantGaussianPolicy", "constant_feature"]


def constant_feature(x: torch.Tensor) -> torch.Tensor:
    """``phi(x) = 1`` ``[..., 1]``: a mean (or std) that ignores the state."""
    return torch.ones(*x.shape[:-1], 1, dtype=x.dtype, device=x.device)


class _LinearGaussian(StochasticPolicy):
    """Linear mean; subclasses give the scale (``_scale``: std ``[N, k]`` when ``diag``, else a
    lower-triangular ``L [N, k, k]``) and its score (``_grad_scale``)."""

    diag = True
    _param_names = ("W",)

    def __init__(self, in_dim, out_dim, *, n_runs=1, features=None, n_features=None, weights=None,
                 seed=None, dtype=torch.float64):
        super().__init__(in_dim, out_dim, n_runs, features, n_features, dtype=dtype, seed=seed)
        w = 0.0 if weights is None else weights
        self.W = self._new_param(as_runs(w, n_runs, (self.n_features, self.out_dim), dtype, "weights"))

    def _scale(self, xf, r):  # pragma: no cover - abstract
        raise NotImplementedError

    def _grad_scale(self, xf, r, z, scale):
        return z.new_zeros(z.shape[0], 0)

    def _moments(self, xf, r):
        phi = self.phi(xf)
        return phi, per_run_linear(phi, self.W, r), self._scale(xf, r)

    def _mean(self, xf, r):
        return self._moments(xf, r)[1]

    def _sample(self, xf, r):
        _, mu, s = self._moments(xf, r)
        eps = self._randn(*mu.shape)
        return mu + (s * eps if self.diag else (s @ eps.unsqueeze(-1)).squeeze(-1))

    def _log_prob(self, xf, r, a):
        _, mu, s = self._moments(xf, r)
        z = a - mu
        if self.diag:
            y, logdet = z / s, s.abs().log().sum(-1)
        else:
            y = torch.linalg.solve_triangular(s, z.unsqueeze(-1), upper=False).squeeze(-1)
            logdet = torch.diagonal(s, dim1=-2, dim2=-1).abs().log().sum(-1)
        return -0.5 * (y * y).sum(-1) - logdet - 0.5 * self.out_dim * math.log(2 * math.pi)

    def _grad_log_prob(self, xf, r, a):
        phi, mu, s = self._moments(xf, r)
        z = a - mu
        sz = z / (s * s) if self.diag else torch.cholesky_solve(z.unsqueeze(-1), s).squeeze(-1)
        g_s = self._grad_scale(xf, r, z, s)
        N, F, k = z.shape[0], phi.shape[-1], z.shape[-1]
        out = z.new_empty(N, F * k + g_s.shape[-1])   # written in place: a cat would copy [N, F k] again
        torch.mul(phi.unsqueeze(-1), sz.unsqueeze(-2), out=out[:, :F * k].view(N, F, k))
        out[:, F * k:] = g_s
        return out

    def std(self, x=None, runs=None) -> torch.Tensor:
        """Per-dimension standard deviations ``sqrt(diag Sigma)`` (at ``x`` for state-dependent ones)."""
        if x is None:
            x = torch.zeros(self.n_runs, 1, self.in_dim or 1, dtype=self.dtype)
        xf, r, unflat = self._flat(x, runs)
        s = self._scale(xf, r)
        return unflat(s.abs() if self.diag else (s * s).sum(-1).sqrt())


class GaussianPolicy(_LinearGaussian):
    """Gaussian with a fixed covariance: give ``std`` (scalar / ``[k]`` / ``[R, k]``: diagonal) or
    ``cov`` (``[k, k]`` / ``[R, k, k]``, positive definite).  Parameters: ``W`` only."""

    def __init__(self, in_dim, out_dim, *, std=None, cov=None, n_runs=1, features=None, n_features=None,
                 weights=None, seed=None, dtype=torch.float64):
        super().__init__(in_dim, out_dim, n_runs=n_runs, features=features, n_features=n_features,
                         weights=weights, seed=seed, dtype=dtype)
        if (std is None) == (cov is None):
            raise ValueError("GaussianPolicy: give exactly one of std= (diagonal) and cov= (full matrix)")
        self.diag = cov is None
        if self.diag:
            self.register_buffer("fixed_std", as_runs(std, n_runs, (self.out_dim,), dtype, "std"))
        else:
            c = as_runs(cov, n_runs, (self.out_dim, self.out_dim), dtype, "cov")
            L, info = torch.linalg.cholesky_ex(c)
            if bool((info != 0).any()):
                raise ValueError("GaussianPolicy: cov must be symmetric positive definite")
            self.register_buffer("fixed_L", L)

    def _scale(self, xf, r):
        return self.fixed_std[r] if self.diag else self.fixed_L[r]


class DiagonalGaussianPolicy(_LinearGaussian):
    """Diagonal covariance ``diag(sigma^2)`` with learned standard deviations ``sigma [R, k]``."""

    _param_names = ("W", "sigma")

    def __init__(self, in_dim, out_dim, *, std=1.0, **kwargs):
        super().__init__(in_dim, out_dim, **kwargs)
        self.sigma = self._new_param(as_runs(std, self.n_runs, (self.out_dim,), self.dtype, "std"))

    def _scale(self, xf, r):
        return self.sigma[r]

    def _grad_scale(self, xf, r, z, s):
        return -1.0 / s + z * z / s ** 3


class LogStdGaussianPolicy(_LinearGaussian):
    """Diagonal covariance with learned log standard deviations ``s = log sigma`` (``sigma > 0``)."""

    _param_names = ("W", "log_sigma")

    def __init__(self, in_dim, out_dim, *, std=1.0, **kwargs):
        super().__init__(in_dim, out_dim, **kwargs)
        std = torch.as_tensor(std, dtype=self.dtype)
        self.log_sigma = self._new_param(as_runs(std.log(), self.n_runs, (self.out_dim,), self.dtype, "std"))

    def _scale(self, xf, r):
        return self.log_sigma[r].exp()

    def _grad_scale(self, xf, r, z, s):
        return z * z / (s * s) - 1.0


class StateStdGaussianPolicy(_LinearGaussian):
    """Diagonal state-dependent covariance: ``sigma(x) = V' psi(x)`` (a linear regressor on the
    ``std_features`` ``psi``, constant 1 by default), variance ``sigma(x)^2``.

    ``std_weights`` initialises ``V`` (``[n_std_features, k]`` or ``[R, ...]``); by default ``V`` is
    ``std`` on a constant feature.
    """

    _param_names = ("W", "V")

    def __init__(self, in_dim, out_dim, *, std=1.0, std_features: Callable | None = None,
                 n_std_features: int | None = None, std_weights=None, **kwargs):
        super().__init__(in_dim, out_dim, **kwargs)
        self.std_features = std_features or constant_feature
        if n_std_features is None:
            n_std_features = 1 if std_features is None else int(
                self.std_features(torch.zeros(1, self.in_dim, dtype=self.dtype)).shape[-1])
        if std_weights is None:
            if std_features is not None:
                raise ValueError("StateStdGaussianPolicy: give std_weights to initialise the std regressor")
            std_weights = torch.as_tensor(std, dtype=self.dtype).expand(self.out_dim).reshape(1, -1)
        self.V = self._new_param(as_runs(std_weights, self.n_runs, (n_std_features, self.out_dim),
                                         self.dtype, "std_weights"))

    def _psi(self, xf):
        return self.std_features(xf).to(self.dtype)

    def _scale(self, xf, r):
        return per_run_linear(self._psi(xf), self.V, r)

    def _grad_scale(self, xf, r, z, s):
        d = -1.0 / s + z * z / s ** 3
        return (self._psi(xf).unsqueeze(-1) * d.unsqueeze(-2)).reshape(z.shape[0], -1)


class CholeskyGaussianPolicy(_LinearGaussian):
    """Full covariance ``Sigma = L L'`` with ``L`` lower triangular; the parameters are the entries
    of ``tril(L)`` in row-major order (``torch.tril_indices``)."""

    diag = False
    _param_names = ("W", "L_entries")

    def __init__(self, in_dim, out_dim, *, cov=None, **kwargs):
        super().__init__(in_dim, out_dim, **kwargs)
        k = self.out_dim
        c = as_runs(torch.eye(k) if cov is None else cov, self.n_runs, (k, k), self.dtype, "cov")
        L = torch.linalg.cholesky(c)
        self.register_buffer("_tril", torch.tril_indices(k, k), persistent=False)
        self.L_entries = self._new_param(L[:, self._tril[0], self._tril[1]])

    def chol(self) -> torch.Tensor:
        """``L [R, k, k]``."""
        k = self.out_dim
        L = self.L_entries.new_zeros(self.n_runs, k, k)
        L[:, self._tril[0], self._tril[1]] = self.L_entries
        return L

    def _scale(self, xf, r):
        return self.chol()[r]

    def _grad_scale(self, xf, r, z, L):
        sz = torch.cholesky_solve(z.unsqueeze(-1), L).squeeze(-1)          # Sigma^-1 z
        g = sz.unsqueeze(-1) * (L.transpose(-1, -2) @ sz.unsqueeze(-1)).transpose(-1, -2)  # sz (L' sz)'
        g = g - torch.diag_embed(1.0 / torch.diagonal(L, dim1=-2, dim2=-1))
        return g[:, self._tril[0], self._tril[1]]


class ConstantGaussianPolicy(GaussianPolicy):
    """``u ~ N(mu, diag(std^2))``, ignoring the state (e.g. the ship's high level, ``mu = [75, 75]``,
    ``std = [40, 40]``).  Parameters: ``mu [R, k]``; the covariance is fixed."""

    def __init__(self, mu, std, *, n_runs=1, in_dim=None, seed=None, dtype=torch.float64):
        mu = torch.as_tensor(mu, dtype=dtype)
        k = mu.shape[-1]
        super().__init__(in_dim, k, std=std, n_runs=n_runs, features=constant_feature, n_features=1,
                         weights=mu.unsqueeze(-2), seed=seed, dtype=dtype)

    @property
    def mu(self) -> torch.Tensor:
        return self.W[:, 0]
