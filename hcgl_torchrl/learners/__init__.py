"""Policy-search learners batched over runs (thesis §2.1, §3.9, §3.10): each consumes a control
block's induced data through ``observe(data)`` and updates run ``r`` from run ``r``'s episodes only;
:mod:`.torchrl_loss`: any TorchRL loss as a control block's learner."""
from .base import EpisodicLearner, NonFiniteReturnError
from .black_box import PGPE, REPS, RWR, BlackBoxLearner
from .buffer import EpisodeBatch, EpisodeBuffer
from .policy_gradient import ENAC, GPOMDP, REINFORCE, PolicyGradient
from .reps import reps_weights
from .rollout import EpisodeRunner, LinearReward
from .steps import AdaptiveStep, FixedStep, StepRule
from .torchrl_loss import LossLearner, ddpg_learner, dqn_loss_learner, ppo_learner, sac_learner, td3_learner

__all__ = ["EpisodicLearner", "NonFiniteReturnError", "EpisodeBatch", "EpisodeBuffer", "PolicyGradient",
           "REINFORCE", "GPOMDP", "ENAC", "BlackBoxLearner", "PGPE", "RWR", "REPS", "reps_weights",
           "StepRule", "FixedStep", "AdaptiveStep", "EpisodeRunner", "LinearReward", "LossLearner", "sac_learner", "td3_learner",
           "ddpg_learner", "dqn_loss_learner", "ppo_learner"]
