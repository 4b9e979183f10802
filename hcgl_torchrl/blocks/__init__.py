"""Blocks of the control graph (thesis §4.1.3)."""
from .accumulator import RewardAccumulator
from .base import Block, Carried
from .control import ControlBlock, Learner
from .function import ConstantBlock, DelayBlock, FunctionBlock
from .hold import HoldBlock
from .reward import LinearRewardBlock
from .selector import SelectorBlock

__all__ = ["Block", "Carried", "ControlBlock", "Learner", "FunctionBlock", "ConstantBlock", "DelayBlock", "HoldBlock",
           "RewardAccumulator", "SelectorBlock", "LinearRewardBlock"]
