"""A hand-made two-level run (the saved transitions of a C_H / C_L graph, written by hand) whose C_L
induced episodes are worked out by hand: tests/hcgl_torchrl/io/test_blocks.py checks the selector
against them, test_minari.py and tests/irl/ the export, the loaders and the CLI on the same run.

Imported as ``from block_run import ...`` (tests/hcgl_torchrl/conftest.py puts this folder on ``sys.path``)."""
import torch
from tensordict import TensorDict

from hcgl_torchrl import ACTION, REWARD, STATE, ControlBlock, ControlGraph, FunctionBlock, RewardAccumulator


def x_of(e, t):
    return [100.0 * e + t, 0.5]


def terminal_x_of(e, t):
    return [100.0 * e + t + 0.5, -1.0]


# (env, t, decision, alarm, done, terminated); env 0: env episodes t 0..5 (terminated) and 6..9 (cut);
# env 1: a gated block (decides at t 0, 2, 3, 5), episode truncated at t 5; env 2 starts mid-episode.
STREAMS = [
    [(0, t, True, t in (2, 8), t == 5, t == 5) for t in range(10)],
    [(1, t, t in (0, 2, 3, 5), t == 3, t == 5, False) for t in range(6)],
    [(2, t, True, False, t == 5, True) for t in range(3, 6)],
]


def block_run():
    """Flat transitions with C_L's keys (and C_H's input, no alarm), rows interleaved in time order."""
    rows = sorted((r for s in STREAMS for r in s), key=lambda r: (r[1], r[0]))
    e = torch.tensor([r[0] for r in rows])
    t = torch.tensor([r[1] for r in rows])
    col = lambda i: torch.tensor([r[i] for r in rows]).unsqueeze(-1)  # noqa: E731
    x = torch.tensor([x_of(r[0], r[1]) for r in rows], dtype=torch.float64)
    nx = torch.tensor([terminal_x_of(r[0], r[1]) for r in rows], dtype=torch.float64)   # read only at done rows
    M = len(rows)
    return TensorDict({
        "run": torch.zeros(M, 1, dtype=torch.long), "env": e.unsqueeze(-1), "t": t.unsqueeze(-1),
        "hcgl": {"C_L": {"in": x, "out": (1000.0 + x[:, :1]), "decision": col(2)},
                 "C_H": {"in": x, "out": x, "decision": col(2)}},
        "next": {"done": col(4), "terminated": col(5), "truncated": col(4) & ~col(5),
                 "hcgl": {"C_L": {"alarm": col(3), "in": nx}}},
    }, batch_size=[M])


# the C_L episodes, worked out by hand: (env, decision steps, next states, ended by)
EXPECTED = [
    (0, [0, 1], [x_of(0, 1), x_of(0, 2)], "local"),             # alarm at t 2 (a decision that starts nothing)
    (0, [3, 4, 5], [x_of(0, 4), x_of(0, 5), terminal_x_of(0, 5)], "terminated"),   # env episode ends at t 5
    (0, [6, 7], [x_of(0, 7), x_of(0, 8)], "local"),             # alarm at t 8; t 9 is cut by the end of data
    (1, [0, 2], [x_of(1, 2), x_of(1, 3)], "local"),             # gated: next state at the next decision
    (1, [5], [terminal_x_of(1, 5)], "truncated"),
]


def two_level_graph():
    """C_L (horizon 2, action 1) on [x, C_H's output], rewarded by 2 x; C_H decides on C_L's alarm and is
    rewarded by a 0.5-discounted accumulator (tests/hcgl_torchrl/test_induced.py, io/test_blocks.py)."""
    g = ControlGraph()
    g.add("C_H", ControlBlock(lambda x: 10 * x, learner=None))
    g.add("C_L", ControlBlock(lambda s: torch.ones_like(s[..., :1]), horizon=2))
    g.add("acc", RewardAccumulator("discounted", 0.5))
    g.add("R_L", FunctionBlock(lambda x: 2 * x))
    g.data(STATE, "C_H").data(STATE, "C_L").data("C_H", "C_L").data("C_L", ACTION)
    g.alarm("C_L", "C_H").data(REWARD, "acc").alarm("C_L", "acc").reward("acc", "C_H")
    g.data(STATE, "R_L").reward("R_L", "C_L")
    return g
