"""Errors of the IRL package: bad demonstrations and failed or infeasible reward recovery."""
from __future__ import annotations

__all__ = ["DemonstrationError", "IRLSolverError"]


class DemonstrationError(ValueError):
    """The demonstrations (or what they are paired with: reward features, policy model, number of
    parameters) cannot be used; the message says what is wrong, where, and how to fix it."""


class IRLSolverError(RuntimeError):
    """A phase-2 solve failed or is infeasible; the message names the constraint and what to relax.

    ``constraint`` names it (``"simplex"``, ``"hessian"``, ``"curvature"``, ``"emirl"``); ``best`` is, for an
    infeasible Hessian or curvature constraint, the lowest value of its left-hand side reachable on the
    simplex (``lambda_max`` or ``g'Hg``), so a caller may retry with a bound it can meet; ``reference``, where
    the solver knows it, is the same left-hand side at the unconstrained optimum (the weakest bound there is:
    :func:`irl.experiments.common.solve_or_relax` relaxes between the two when ``best`` is not negative)."""

    def __init__(self, message: str, constraint: str = "simplex", best: float | None = None,
                 reference: float | None = None):
        super().__init__(message)
        self.constraint, self.best, self.reference = constraint, best, reference
