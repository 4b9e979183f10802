"""hcgl_torchrl: Hierarchical Control Graph Learning on TorchRL (thesis Chapter 4).

The names below are imported on first use (PEP 562): ``from hcgl_torchrl import ControlGraph`` works
as usual, while a tool that needs only a light submodule (``hcgl_torchrl.io``: reading a saved
``transitions/`` folder) does not pay for TorchRL's import.
"""
from ._lazy import lazy_exports

_EXPORTS = {"Block": "blocks", "ConstantBlock": "blocks", "ControlBlock": "blocks", "DelayBlock": "blocks",
            "FunctionBlock": "blocks", "HoldBlock": "blocks", "Learner": "blocks", "RewardAccumulator": "blocks",
            "SelectorBlock": "blocks", "ACTION": "graph", "REWARD": "graph", "STATE": "graph",
            "CompiledGraph": "graph", "ControlGraph": "graph", "EnvKey": "graph", "as_runs_env": "graph"}

__all__ = ["ControlGraph", "CompiledGraph", "STATE", "ACTION", "REWARD", "EnvKey", "as_runs_env", "Block",
           "FunctionBlock", "ConstantBlock", "ControlBlock", "DelayBlock", "HoldBlock", "RewardAccumulator",
           "SelectorBlock", "Learner"]


__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
