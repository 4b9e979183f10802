"""What phase 2 returns: the reward weights and the diagnostics that judge them."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import torch

from ..features import ActiveFeatures

__all__ = ["RewardEstimate", "diagnostics"]


@dataclass
class RewardEstimate:
    """``omega [K]`` on the simplex (0 for dropped features) and, at ``omega``: the gradient norm
    ``||M omega||``, the Hessian's eigenvalues (PGPE methods) and the curvature ``g'Hg``."""

    omega: torch.Tensor
    method: str
    active: ActiveFeatures
    grad_norm: float
    hessian_eigenvalues: list | None = None
    curvature: float | None = None
    info: dict = field(default_factory=dict)

    def as_dict(self) -> dict:
        return {"method": self.method, "omega": [float(v) for v in self.omega],
                "active_features": self.active.index.tolist(), "dropped_constant": self.active.constant,
                "dropped_unseen": self.active.unseen, "grad_norm": self.grad_norm,
                "hessian_eigenvalues": self.hessian_eigenvalues, "curvature": self.curvature, **self.info}


def diagnostics(M, H, omega_active) -> dict:
    """``grad_norm``, ``hessian_eigenvalues`` (ascending) and ``curvature`` at ``omega`` (active part)."""
    M = M.detach().cpu().numpy() if isinstance(M, torch.Tensor) else np.asarray(M)
    w = np.asarray(omega_active, dtype=np.float64)
    g = M @ w
    out = {"grad_norm": float(np.linalg.norm(g)), "hessian_eigenvalues": None, "curvature": None}
    if H is not None:
        H = H.detach().cpu().numpy() if isinstance(H, torch.Tensor) else np.asarray(H)
        Hw = np.einsum("k,kpq->pq", w, H)
        out["hessian_eigenvalues"] = [float(v) for v in np.linalg.eigvalsh(0.5 * (Hw + Hw.T))]
        out["curvature"] = float(g @ Hw @ g)
    return out
