"""Classification-based batch IRL baselines for finite actions (thesis §2.4, §5.6.3): CSI (Klein et al.
2013) and SCIRL (Klein et al. 2012), on demonstrations whose continuous actions are put into uniformly
spaced bins (:class:`ActionBins`).  See docs/irl_ship.md for where they depart from the papers."""
from .common import ActionBins, StepData, large_margin, step_data
from .csi import CSIResult, csi
from .scirl import SCIRLResult, scirl

__all__ = ["ActionBins", "StepData", "step_data", "large_margin", "csi", "CSIResult", "scirl", "SCIRLResult"]
