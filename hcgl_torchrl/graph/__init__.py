"""The control graph: builder, compiled policy, environment transforms and diagrams (thesis §4.1)."""
from .builder import ACTION, REWARD, STATE, ControlGraph, Edge
from .compiled import ActionInterface, CompiledGraph
from .errors import (CycleError, DuplicateBlockError, EdgeError, GraphError, NoActionDriverError,
                     ShapeMismatchError, UnconnectedInputError, UnknownBlockError)
from .observation import EnvKey, ObservationKeyError, StateInterface
from .runs import RunsEnv, as_runs_env
from .transforms import RewardInterface

__all__ = ["ControlGraph", "Edge", "STATE", "ACTION", "REWARD", "EnvKey", "CompiledGraph", "ActionInterface",
           "StateInterface", "RewardInterface", "as_runs_env", "RunsEnv", "GraphError", "CycleError",
           "DuplicateBlockError", "EdgeError", "NoActionDriverError", "ObservationKeyError", "ShapeMismatchError",
           "UnconnectedInputError", "UnknownBlockError"]
