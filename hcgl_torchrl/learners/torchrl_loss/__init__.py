"""Any TorchRL loss (``torchrl.objectives.LossModule``) as a control block's learner, with per-run
networks, owned RNG streams and the block's induced data mapped onto the loss's keys."""
from .factories import ddpg_learner, dqn_loss_learner, ppo_learner, sac_learner, td3_learner
from .learner import ON_POLICY, LossLearner
from .policy import LossPolicy, OwnedRNG
from .stacking import RunLinear, StackingError, stack_loss_networks

__all__ = ["LossLearner", "LossPolicy", "OwnedRNG", "RunLinear", "StackingError", "stack_loss_networks",
           "ON_POLICY", "sac_learner", "td3_learner", "ddpg_learner", "dqn_loss_learner", "ppo_learner"]
