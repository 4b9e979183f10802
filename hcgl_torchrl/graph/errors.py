"""Validation errors of :meth:`ControlGraph.compile`; each message names the block, the edge and the fix."""


class GraphError(ValueError):
    """Base class of every control-graph validation error."""


class DuplicateBlockError(GraphError):
    pass


class UnknownBlockError(GraphError):
    pass


class UnconnectedInputError(GraphError):
    pass


class ShapeMismatchError(GraphError):
    pass


class CycleError(GraphError):
    pass


class NoActionDriverError(GraphError):
    pass


class EdgeError(GraphError):
    """An edge of the wrong kind for its endpoints (e.g. a data edge into a selector chain)."""
