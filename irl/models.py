"""Linear-Gaussian policy models of the experts (thesis §5.2.1): ``u ~ N(Psi(x) theta, Sigma)``.

``Psi(x) [..., d_u, P]`` is the thesis's ``phi(x)'`` (the action mean is linear in the parameters
``theta [P]``).  Two models:

* :class:`LinearFeatureModel`: ``u = W' f(x)`` with ``W [F, d_u]`` flattened row-major into
  ``theta`` (index ``f * d_u + k``), the layout of :class:`hcgl_torchrl.policies.LinearPolicy` and
  :class:`hcgl_torchrl.policies.GaussianPolicy`; ``f`` is any feature module (identity by default);
* :class:`DiagonalGainModel`: ``u_k = theta_k x_k`` (the LQR experts' diagonal gains, §5.6.1).

``score(x, u, theta, std)`` is the step-based ``grad_theta log pi(u|x) = Psi' Sigma^-1 (u - Psi theta)``
used by GIRL; :mod:`irl.phase1` uses ``design`` for the closed-form fits.
"""
from __future__ import annotations

import torch
from torch import nn

from .errors import DemonstrationError

__all__ = ["LinearFeatureModel", "DiagonalGainModel", "action_precision"]


def action_precision(std_or_cov, action_dim: int) -> torch.Tensor:
    """``Sigma^-1 [d_u, d_u]`` from a std (scalar or ``[d_u]``) or a covariance ``[d_u, d_u]``."""
    s = torch.as_tensor(std_or_cov, dtype=torch.float64)
    if s.ndim <= 1:
        s = s.expand(action_dim)
        if not bool((s > 0).all()):
            raise ValueError(f"the action std must be positive, got {s.tolist()}")
        return torch.diag(s ** -2)
    if s.shape != (action_dim, action_dim):
        raise ValueError(f"the action covariance must be [{action_dim}, {action_dim}], got {list(s.shape)}")
    return torch.linalg.inv(s)


class _LinearGaussianModel(nn.Module):
    n_params: int
    action_dim: int
    in_dim: int | None

    def design(self, x: torch.Tensor) -> torch.Tensor:  # pragma: no cover - abstract
        raise NotImplementedError

    def check(self, demos) -> None:
        """Raise a :class:`~irl.errors.DemonstrationError` if the model does not fit ``demos``."""
        if self.in_dim is not None and demos.obs_dim != self.in_dim:
            raise DemonstrationError(f"{type(self).__name__} reads states of size {self.in_dim}, the demonstrations "
                                     f"from {demos.source} have size {demos.obs_dim}")
        if demos.action_dim != self.action_dim:
            raise DemonstrationError(f"{type(self).__name__} outputs actions of size {self.action_dim}, the "
                                     f"demonstrations from {demos.source} have size {demos.action_dim}")

    def mean(self, x: torch.Tensor, theta: torch.Tensor) -> torch.Tensor:
        """``Psi(x) theta`` with ``theta`` broadcast against ``x``'s leading shape."""
        return torch.einsum("...up,...p->...u", self.design(x), theta)

    def score(self, x, u, theta, std_or_cov) -> torch.Tensor:
        """``Psi' Sigma^-1 (u - Psi theta)`` ``[..., P]``."""
        psi = self.design(x)
        prec = action_precision(std_or_cov, self.action_dim)
        z = u - torch.einsum("...up,...p->...u", psi, theta)
        return torch.einsum("...up,uv,...v->...p", psi, prec, z)


class LinearFeatureModel(_LinearGaussianModel):
    """``u = W' f(x)``, ``theta = vec(W)`` row-major (``W [F, d_u]``)."""

    def __init__(self, action_dim: int, in_dim: int | None = None, features: nn.Module | None = None):
        super().__init__()
        self.features, self.action_dim = features, int(action_dim)
        if features is None:
            if in_dim is None:
                raise ValueError("LinearFeatureModel: give in_dim (identity features) or a feature module")
            self.n_features, self.in_dim = int(in_dim), int(in_dim)
        else:
            self.n_features = int(features.n_features)
            self.in_dim = getattr(features, "in_dim", in_dim)
        self.n_params = self.n_features * self.action_dim
        self.register_buffer("_eye", torch.eye(self.action_dim, dtype=torch.float64), persistent=False)

    def phi(self, x: torch.Tensor) -> torch.Tensor:
        return (x if self.features is None else self.features(x)).to(torch.float64)

    def design(self, x):
        f = self.phi(x)                                             # [..., F]
        # Psi[k, f * U + k'] = f_f * delta(k, k')
        return torch.einsum("...f,uv->...ufv", f, self._eye).reshape(*f.shape[:-1], self.action_dim, -1)


class DiagonalGainModel(_LinearGaussianModel):
    """``u_k = theta_k x_k`` (``Psi(x) = diag(x)``, ``P = d_u = d_x``)."""

    def __init__(self, dim: int):
        super().__init__()
        self.n_params = self.action_dim = self.in_dim = int(dim)

    def design(self, x):
        return torch.diag_embed(x.to(torch.float64))
