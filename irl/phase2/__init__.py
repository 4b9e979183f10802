"""Phase 2, reward recovery on the simplex (thesis §3.12, §5.3-5.5): GIRL, SOME-IRL (plain, Hessian
SDP or cutting planes, curvature heuristic) and EM-IRL, on gradient matrices computed once
(:mod:`.gradients`).  The constrained solvers return a :class:`ConstrainedSolution` (weights and how
the constraint was met)."""
from .curvature import curvature_slsqp
from .emirl import em_irl
from .girl import girl, girl_terms, solve_girl
from .gradients import gaussian_score, gpomdp_gradient, pgpe_gradient, pgpe_hessian, reinforce_gradient
from .hessian_cuts import IterationCapError, hessian_cuts
from .result import RewardEstimate
from .someirl import CONSTRAINTS, DEFAULT_EPS, solve_some_irl, some_irl, some_irl_terms
from .solvers import ConstrainedSolution

__all__ = ["girl", "girl_terms", "solve_girl", "some_irl", "some_irl_terms", "solve_some_irl", "em_irl",
           "RewardEstimate", "CONSTRAINTS", "DEFAULT_EPS", "gaussian_score", "pgpe_gradient", "pgpe_hessian",
           "gpomdp_gradient", "reinforce_gradient", "curvature_slsqp", "hessian_cuts", "IterationCapError",
           "ConstrainedSolution"]
