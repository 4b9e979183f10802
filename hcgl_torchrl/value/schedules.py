"""Exploration schedules: a value as a function of a per-run counter ``t`` (decisions or episodes).

A schedule is a plain callable ``schedule(t) -> value`` on a float tensor ``t`` of shape ``[R]`` (one
counter per run), plus the ``unit`` it counts in.  The learner that owns an exploration module
advances its counters from the induced data it observes (:func:`counts_per_run`), so a run's
schedule moves only with that run's own decisions or episodes, and only while it learns.

* :class:`Constant` — ``value``.
* :class:`Linear` — ``start`` to ``end`` linearly over ``steps``, then ``end`` (TorchRL's
  ``EGreedyModule`` annealing).
* :class:`Power` — ``scale * max(t, 1)^(-exponent)``; ``Power(scale=1, exponent=1/5)`` is the
  prey-predator temperature ``tau(t) = t^(-1/5)`` (thesis §4.3.3).
* :class:`StepDecay` — ``value`` for the first ``delay`` counts, then divided by ``factor`` every
  ``every`` counts: the Ghavamzadeh baseline's epsilon (0.1 for 4 epochs of 800 episodes, then
  divided by 1.01 every 50 episodes) is
  ``StepDecay(value=0.1, factor=1.01, every=50, delay=3200, unit="episodes")``.
"""
from __future__ import annotations

from dataclasses import dataclass

import torch

__all__ = ["Schedule", "Constant", "Linear", "Power", "StepDecay", "UNITS", "counts_per_run"]

UNITS = ("decisions", "episodes")


@dataclass
class Schedule:
    unit: str = "decisions"
    """What the counter ``t`` counts: ``"decisions"`` (the block's induced transitions) or
    ``"episodes"`` (its complete induced episodes)."""

    def __post_init__(self):
        if self.unit not in UNITS:
            raise ValueError(f"{type(self).__name__}: unit must be one of {UNITS}, got {self.unit!r}")

    def __call__(self, t: torch.Tensor) -> torch.Tensor:
        raise NotImplementedError


@dataclass
class Constant(Schedule):
    value: float = 0.1
    """The constant value."""

    def __call__(self, t):
        return torch.full_like(t, self.value, dtype=torch.get_default_dtype())


@dataclass
class Linear(Schedule):
    start: float = 1.0
    """Value at ``t = 0``."""
    end: float = 0.05
    """Value from ``t = steps`` on."""
    steps: int = 1000
    """Length of the linear ramp, in ``unit``."""

    def __call__(self, t):
        frac = (t.to(torch.get_default_dtype()) / max(self.steps, 1)).clamp(max=1.0)
        return self.start + (self.end - self.start) * frac


@dataclass
class Power(Schedule):
    scale: float = 1.0
    """Value at ``t <= 1``."""
    exponent: float = 0.2
    """Decay exponent: ``scale * max(t, 1)^(-exponent)``."""

    def __call__(self, t):
        return self.scale * t.to(torch.get_default_dtype()).clamp(min=1.0).pow(-self.exponent)


@dataclass
class StepDecay(Schedule):
    value: float = 0.1
    """Value during the first ``delay`` counts."""
    factor: float = 1.01
    """Divisor applied every ``every`` counts after ``delay``."""
    every: int = 50
    """Counts between two divisions."""
    delay: int = 0
    """Counts before the first division."""

    def __call__(self, t):
        k = torch.div((t - self.delay).clamp(min=0), self.every, rounding_mode="floor")
        return self.value / self.factor ** k.to(torch.get_default_dtype())


def counts_per_run(data, n_runs: int) -> dict[str, torch.Tensor]:
    """Decisions (transitions) and complete episodes per run in one :class:`InducedData`."""
    return {"decisions": torch.bincount(data.transitions["run"].long(), minlength=n_runs)[:n_runs],
            "episodes": torch.bincount(data.episodes["run"].long(), minlength=n_runs)[:n_runs]}
