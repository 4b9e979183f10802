"""Gradient-based inverse reinforcement learning from saved demonstrations (thesis Chapter 5, §3.12).

Phase 1 (:mod:`irl.phase1`) estimates each trajectory's policy parameters and the experts'
distribution; phase 2 (:mod:`irl.phase2`) recovers linear reward weights on the simplex: GIRL,
SOME-IRL (plain / Hessian SDP / curvature heuristic) and EM-IRL.  :mod:`irl.experiments` reproduces
the thesis's LQR and NLS experiments (``python train.py +exp=irl_lqr``), :mod:`irl.cli` runs the
pipeline on a user's replay buffer (``python -m irl.cli --data <folder> ...``).  See docs/irl.md.
"""
from .data import DemoKeys, Demonstrations
from .errors import DemonstrationError, IRLSolverError
from .features import StateFeatures, active_features, feature_returns, step_features
from .models import DiagonalGainModel, LinearFeatureModel

__all__ = ["Demonstrations", "DemoKeys", "DemonstrationError", "IRLSolverError", "StateFeatures", "feature_returns", "step_features", "active_features", "LinearFeatureModel", "DiagonalGainModel"]
