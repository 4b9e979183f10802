"""Batched torch environments of the thesis (Appendix A), as TorchRL ``EnvBase`` subclasses."""
from ._base import BatchedEnv, as_batch_size, wrap_angle
from .lqr import LQREnv, LQRParams, lqr_irl_matrices
from .nls import NLSEnv, NLSParams
from .prey_predator import PreyPredatorEnv, PreyPredatorParams
from .segway import SegwayEnv, SegwayParams
from .ship_steering import ShipSteeringEnv, ShipSteeringParams

__all__ = ["BatchedEnv", "as_batch_size", "wrap_angle", "LQREnv", "LQRParams", "lqr_irl_matrices",
           "NLSEnv", "NLSParams", "ShipSteeringEnv", "ShipSteeringParams",
           "PreyPredatorEnv", "PreyPredatorParams", "SegwayEnv", "SegwayParams"]

from .gym_api import HCGLGymEnv, register_gym_envs

register_gym_envs()
