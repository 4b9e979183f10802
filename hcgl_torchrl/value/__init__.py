"""Value-based learners for control blocks: DQN, Double DQN (TorchRL ``DQNLoss``) and Watkins
Q(lambda), with greedy / epsilon-greedy / Boltzmann policies and per-run replay buffers; both on
:class:`ValueLearner`, the base that owns their shared loop."""
from .base import ValueLearner
from .dqn import DQNConfig, DQNLearner
from .exploration import BoltzmannModule, EpsilonGreedyModule, GreedyModule
from .networks import LinearQ, StackedMLP
from .policy import QPolicy
from .qlambda import QLambdaConfig, QLambdaLearner
from .replay import ReplayBufferFormatError, RunReplayBuffer
from .schedules import Constant, Linear, Power, StepDecay

__all__ = ["ValueLearner", "DQNConfig", "DQNLearner", "QLambdaConfig", "QLambdaLearner", "QPolicy", "StackedMLP",
           "LinearQ", "GreedyModule", "EpsilonGreedyModule", "BoltzmannModule", "RunReplayBuffer",
           "ReplayBufferFormatError", "Constant", "Linear", "Power", "StepDecay"]
