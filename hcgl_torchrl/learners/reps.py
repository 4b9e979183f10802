"""The episodic REPS dual (Peters et al. 2010; Deisenroth et al. 2013, thesis §2.1), batched over runs.

Maximise ``sum_i w_i J_i`` over sample weights with ``KL(w || uniform) <= eps``.  The dual
``g(eta) = eta eps + eta log(1/n sum_i exp(J_i / eta))`` is convex in ``eta > 0`` with
``g'(eta) = eps - KL(w_eta || uniform)``, ``w_eta ∝ exp(J / eta)``, and ``KL(w_eta)`` decreases from
``log(n / #argmax J)`` (``eta -> 0``) to 0 (``eta -> inf``).  So the minimiser is the root of
``KL(w_eta) = eps``, found by bisection on ``log eta`` (robust: monotone, no step size, no
overflow since ``J`` is shifted by its maximum); when ``eps >= log(n / #argmax)`` the bound cannot
be active and ``eta`` takes its lower bracket (weights on the best samples).
"""
from __future__ import annotations

import math

import torch

__all__ = ["reps_weights", "weights_kl"]


def weights_kl(logw: torch.Tensor) -> torch.Tensor:
    """``KL(w || uniform) = sum_i w_i log(n w_i)`` for normalised log-weights ``[..., n]``."""
    n = logw.shape[-1]
    w = logw.exp()
    return torch.where(w > 0, w * (logw + math.log(n)), torch.zeros_like(w)).sum(-1)


def reps_weights(J: torch.Tensor, eps: float, iters: int = 100):
    """``(w [R, n], eta [R], kl [R])``: normalised REPS weights of returns ``J [R, n]``.

    ``log eta`` is searched in ``[log(spread) - 700, log(spread) + 50]``, ``spread = max J - min J``:
    at the top every ``|J_i - max J| / eta < e^-50`` (KL ~ 0), at the bottom all weight is on the
    maxima, so the bracket holds whatever the outliers (diverging rollouts give returns of 1e12
    next to -300); 100 halvings reach float64 resolution.  Runs whose returns are all equal get
    uniform weights and ``eta = inf``.
    """
    J = J.double()
    A = J - J.max(-1, keepdim=True).values                    # <= 0
    spread = -A.min(-1).values                                 # [R]
    flat = spread <= 0
    s = torch.where(flat, torch.ones_like(spread), spread)
    lo = torch.log(s) - 700.0
    hi = torch.log(s) + 50.0

    def logw(log_eta):
        return torch.log_softmax(A / log_eta.exp().unsqueeze(-1), -1)

    for _ in range(iters):
        mid = 0.5 * (lo + hi)
        too_close = weights_kl(logw(mid)) > eps                # KL too large: eta must grow
        lo = torch.where(too_close, mid, lo)
        hi = torch.where(too_close, hi, mid)
    log_eta = hi                                               # the feasible side: KL <= eps
    lw = logw(log_eta)
    lw = torch.where(flat.unsqueeze(-1), torch.full_like(lw, -math.log(J.shape[-1])), lw)
    eta = torch.where(flat, torch.full_like(spread, float("inf")), log_eta.exp())
    return lw.exp(), eta, weights_kl(lw)
