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


def cycle_message(names: list[str], through_control_block: bool) -> str:
    """The message of a :class:`CycleError` for the loop ``names`` (in data-flow direction, first name
    repeated last) and the fix that works for it: every block of a loop reads its inputs in the same
    cycle (a hold too), and alarm edges carry no data, so only a one-cycle delay on one of its data
    edges breaks it."""
    a, b = names[0], names[1]
    fix = (f"insert a unit delay on one of its data edges, e.g. g.add('{a}_z', DelayBlock(in_dim=<size of "
           f"the output of {a!r}>)) with g.data({a!r}, '{a}_z').data('{a}_z', {b!r}) in place of "
           f"g.data({a!r}, {b!r}) ({b!r} then reads the value {a!r} had in the previous cycle)")
    if through_control_block:
        fix += ("; if a control block only needs to know *when* to decide, replace the data edge with "
                "g.alarm(...) (alarm edges are read one cycle later and carry no data)")
    return (f"the graph has a cycle of data edges: {' -> '.join(names)} (each block reads its inputs in the "
            f"same control cycle, so none can run first); {fix}; a value the graph sends to the environment "
            f"can also be read back from the 'action' interface (the last applied action)")


def alarm_reader_message(edge, dst_class: str) -> str:
    """An alarm edge into a block whose ``forward`` never reads alarms: it would do nothing."""
    return (f"{edge}: {edge.dst!r} ({dst_class}) does not read alarms, the edge would do nothing; alarms go "
            f"into a ControlBlock (decides at once), a HoldBlock (latches its input) or a RewardAccumulator "
            f"(restarts its sum)")
