"""hcgl_torchrl: Hierarchical Control Graph Learning on TorchRL (thesis Chapter 4)."""
from .blocks import (Block, ConstantBlock, ControlBlock, DelayBlock, FunctionBlock, HoldBlock, Learner,
                     RewardAccumulator, SelectorBlock)
from .graph import ACTION, REWARD, STATE, CompiledGraph, ControlGraph, EnvKey, as_runs_env

__all__ = ["ControlGraph", "CompiledGraph", "STATE", "ACTION", "REWARD", "EnvKey", "as_runs_env", "Block",
           "FunctionBlock", "ConstantBlock", "ControlBlock", "DelayBlock", "HoldBlock", "RewardAccumulator",
           "SelectorBlock", "Learner"]
