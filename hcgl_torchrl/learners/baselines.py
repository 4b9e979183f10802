"""The variance-minimising baseline shared by the policy-gradient estimators (thesis §2.1).

For a gradient estimate ``g_k = 1/n sum_i s_{i,k} (J_i - b_k)`` the baseline that minimises the
variance of ``g_k`` is ``b_k = sum_i s_{i,k}^2 J_i / sum_i s_{i,k}^2`` (Peters & Schaal 2008),
component by component: REINFORCE takes ``s_i`` = the episode's summed score, PGPE the score of the
episode's parameters, GPOMDP the score summed up to each decision.  :func:`safe_ratio` is that
quotient with ``0`` where a component's denominator is ``0`` (a parameter no episode moved).
"""
from __future__ import annotations

import torch

__all__ = ["safe_ratio", "optimal_baseline"]


def safe_ratio(num: torch.Tensor, den: torch.Tensor) -> torch.Tensor:
    """``num / den`` elementwise, ``0`` where ``den <= 0`` (never ``inf`` or ``NaN`` from ``den = 0``)."""
    return torch.where(den > 0, num / den.clamp_min(torch.finfo(den.dtype).tiny), torch.zeros_like(num))


def optimal_baseline(s: torch.Tensor, J: torch.Tensor, dim: int = 1) -> torch.Tensor:
    """``b = sum s^2 J / sum s^2`` over the episodes' dimension ``dim`` of the scores ``s`` and the
    returns ``J`` (broadcast against ``s``, e.g. ``[R, n, P]`` and ``[R, n, 1]`` give ``[R, P]``)."""
    ss = s * s
    return safe_ratio((ss * J).sum(dim), ss.sum(dim))
