"""Step rules of the gradient learners (thesis §3.9.1).

A step rule maps the gradient estimate ``g [R, P]`` of each run to the update ``Delta theta [R, P]``
and the step size used ``[R]``:

* :class:`FixedStep`: ``Delta theta = alpha g``;
* :class:`AdaptiveStep`: the norm-bounded step ``Delta theta = argmax_d d' g s.t. d' M d <= eps``
  with the Euclidean metric ``M = I``, i.e. ``Delta theta = sqrt(eps / g'g) g`` (so
  ``||Delta theta||^2 = eps``); a zero gradient gives a zero step, and the size is capped
  (``max_size``, 5e7 as in the original code).
"""
from __future__ import annotations

import torch

__all__ = ["StepRule", "FixedStep", "AdaptiveStep", "as_step_rule"]


class StepRule:
    def __call__(self, g: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:  # pragma: no cover
        raise NotImplementedError


class FixedStep(StepRule):
    """``Delta theta = lr * g`` (fixed learning rate)."""

    def __init__(self, lr: float):
        self.lr = float(lr)

    def __call__(self, g):
        return self.lr * g, torch.full(g.shape[:-1], self.lr, dtype=g.dtype, device=g.device)

    def __repr__(self):
        return f"FixedStep(lr={self.lr})"


class AdaptiveStep(StepRule):
    """``Delta theta = sqrt(eps / g'g) g`` (thesis §3.9.1, Euclidean metric).

    The step size is capped at ``max_size`` (*orig*: MushroomRL clamps its multiplier so the size
    is at most ``5e7``), so a gradient that is pure round-off (all returns equal) does not become a
    full-length step in a random direction.
    """

    def __init__(self, eps: float, max_size: float = 5e7):
        if eps <= 0:
            raise ValueError(f"AdaptiveStep: eps must be positive, got {eps!r}")
        self.eps, self.max_size = float(eps), float(max_size)

    def __call__(self, g):
        gg = (g * g).sum(-1)
        size = torch.sqrt(self.eps / gg.clamp_min(torch.finfo(g.dtype).tiny)).clamp(max=self.max_size)
        size = torch.where(gg > 0, size, torch.zeros_like(gg))
        return size.unsqueeze(-1) * g, size

    def __repr__(self):
        return f"AdaptiveStep(eps={self.eps}, max_size={self.max_size})"


def as_step_rule(step) -> StepRule:
    """A :class:`StepRule`, or a float meaning ``FixedStep(lr=float)``."""
    if isinstance(step, StepRule):
        return step
    if isinstance(step, (int, float)):
        return FixedStep(step)
    raise TypeError(f"step must be a StepRule (FixedStep, AdaptiveStep) or a learning rate; got {step!r}")
