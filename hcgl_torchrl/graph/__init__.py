"""The control graph: builder, compiled policy, environment transforms and diagrams (thesis §4.1)."""
from .builder import ACTION, REWARD, STATE, ControlGraph, Edge
from .compiled import ActionInterface, CompiledGraph
from .errors import (CycleError, DuplicateBlockError, EdgeError, GraphError, NoActionDriverError,
                     ShapeMismatchError, UnconnectedInputError, UnknownBlockError)
from .transforms import RewardInterface

__all__ = ["ControlGraph", "Edge", "STATE", "ACTION", "REWARD", "CompiledGraph", "ActionInterface",
           "RewardInterface", "GraphError", "CycleError", "DuplicateBlockError", "EdgeError",
           "NoActionDriverError", "ShapeMismatchError", "UnconnectedInputError", "UnknownBlockError"]
