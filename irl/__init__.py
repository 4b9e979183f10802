"""Gradient-based inverse reinforcement learning from saved demonstrations (thesis Chapter 5, §3.12).

Phase 1 (:mod:`irl.phase1`) estimates each trajectory's policy parameters and the experts'
distribution; phase 2 (:mod:`irl.phase2`) recovers linear reward weights on the simplex: GIRL,
SOME-IRL (plain / Hessian SDP / curvature heuristic) and EM-IRL.  :mod:`irl.experiments` reproduces
the thesis's LQR and NLS experiments (``python train.py +exp=irl_lqr``), :mod:`irl.cli` runs the
pipeline on a user's replay buffer (``python -m irl.cli --data <folder> ...``).  See docs/irl.md.

The names below are imported on first use (PEP 562), so ``python -m irl.cli --help`` starts without
loading torch.
"""
from hcgl_torchrl._lazy import lazy_exports

_EXPORTS = {"Demonstrations": "data", "DemoKeys": "data", "DemonstrationError": "errors",
            "IRLSolverError": "errors", "StateFeatures": "features", "feature_returns": "features",
            "step_features": "features", "active_features": "features", "LinearFeatureModel": "models",
            "DiagonalGainModel": "models"}

__all__ = list(_EXPORTS)


__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
