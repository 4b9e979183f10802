"""Block-level demonstrations (hcgl_torchrl.io.blocks): a hand-made two-level run whose C_L induced
episodes are worked out by hand below -- alarms at chosen steps, across environment episode ends, a
gated block, a stream that starts mid-episode -- and the saved next inputs of add_next_inputs."""
import math

import pytest
import torch
from tensordict import TensorDict

from hcgl_torchrl.io.blocks import BlockSelectionError, add_next_inputs, block_episodes, saved_blocks


def _x(e, t):
    return [100.0 * e + t, 0.5]


def _terminal_x(e, t):
    return [100.0 * e + t + 0.5, -1.0]


# (env, t, decision, alarm, done, terminated); env 0: env episodes t 0..5 (terminated) and 6..9 (cut);
# env 1: a gated block (decides at t 0, 2, 3, 5), episode truncated at t 5; env 2 starts mid-episode.
STREAMS = [
    [(0, t, True, t in (2, 8), t == 5, t == 5) for t in range(10)],
    [(1, t, t in (0, 2, 3, 5), t == 3, t == 5, False) for t in range(6)],
    [(2, t, True, False, t == 5, True) for t in range(3, 6)],
]


def _run():
    """Flat transitions with C_L's keys (and C_H's input, no alarm), rows interleaved in time order."""
    rows = sorted((r for s in STREAMS for r in s), key=lambda r: (r[1], r[0]))
    e = torch.tensor([r[0] for r in rows])
    t = torch.tensor([r[1] for r in rows])
    col = lambda i: torch.tensor([r[i] for r in rows]).unsqueeze(-1)  # noqa: E731
    x = torch.tensor([_x(r[0], r[1]) for r in rows], dtype=torch.float64)
    nx = torch.tensor([_terminal_x(r[0], r[1]) for r in rows], dtype=torch.float64)   # read only at done rows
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
    (0, [0, 1], [_x(0, 1), _x(0, 2)], "local"),             # alarm at t 2 (a decision that starts nothing)
    (0, [3, 4, 5], [_x(0, 4), _x(0, 5), _terminal_x(0, 5)], "terminated"),   # env episode ends at t 5
    (0, [6, 7], [_x(0, 7), _x(0, 8)], "local"),             # alarm at t 8; t 9 is cut by the end of data
    (1, [0, 2], [_x(1, 2), _x(1, 3)], "local"),             # gated: next state at the next decision
    (1, [5], [_terminal_x(1, 5)], "truncated"),
]


def test_block_episodes_match_the_hand_trace():
    got = block_episodes(_run(), "C_L")
    assert got.n_dropped == 2               # env 0 from t 9, env 2 (starts at t 3)
    assert got.episodes["length"].tolist() == [len(d) for _, d, _, _ in EXPECTED]
    assert got.episodes["env"].tolist() == [e for e, _, _, _ in EXPECTED]
    assert got.episodes["t"].tolist() == [d[0] for _, d, _, _ in EXPECTED]
    assert got.episodes["local_terminal"].tolist() == [k == "local" for *_, k in EXPECTED]
    assert got.episodes["terminated"].tolist() == [k == "terminated" for *_, k in EXPECTED]
    assert got.episodes["truncated"].tolist() == [k == "truncated" for *_, k in EXPECTED]
    assert list(got.steps.batch_size) == [5, 3]
    for p, (e, dec, nxt, _) in enumerate(EXPECTED):
        L = len(dec)
        assert got.steps["mask"][p].tolist() == [True] * L + [False] * (3 - L)
        assert got.steps["state"][p, :L].tolist() == [_x(e, t) for t in dec]
        assert got.steps["action"][p, :L, 0].tolist() == [1000.0 + 100 * e + t for t in dec]
        assert got.steps["next_state"][p, :L].tolist() == nxt


def test_steps_shaped_r_e_t_give_the_same_episodes():
    td = _run()
    keep = td["env"][:, 0] == 0                          # env 0 only, as a [1, 1, 10] batch
    steps = td[keep].exclude("run", "env").reshape(1, 1, 10)
    got = block_episodes(steps, "C_L")
    assert got.episodes["length"].tolist() == [2, 3, 2] and got.n_dropped == 1


def test_unknown_block_lists_the_blocks_present():
    with pytest.raises(BlockSelectionError, match=r"block 'C_M' has no saved steps.*\['C_H', 'C_L'\]"):
        block_episodes(_run(), "C_M")
    assert saved_blocks(_run()) == {"C_H": False, "C_L": True}


def test_block_without_saved_alarm_is_refused():
    with pytest.raises(BlockSelectionError, match=r"block 'C_H': its alarm .* raises no alarm.*\['C_L'\]"):
        block_episodes(_run(), "C_H")


def test_missing_next_input_names_the_key():
    with pytest.raises(BlockSelectionError, match=r"its next input \('next', 'hcgl', 'C_L', 'in'\)"):
        block_episodes(_run().exclude(("next", "hcgl", "C_L", "in")), "C_L")


class _Graph:
    """Stands in for a compiled graph: C_L's input is 2 * observation; its terminal cycle too."""

    def control_blocks(self):
        return {"C_L": None}

    def terminal_cycle(self, next_td):
        out = next_td.copy()
        out.set(("hcgl", "C_L", "in"), 2 * next_td["observation"])
        return out


def test_add_next_inputs_follows_the_next_step_and_the_terminal_cycle():
    T = 4
    obs = torch.arange(2 * T, dtype=torch.float64).view(1, 1, 2 * T, 1)
    done = torch.zeros(1, 1, 2 * T, 1, dtype=torch.bool)
    done[0, 0, 2] = True                                    # an episode ends inside the first batch
    full = TensorDict({"observation": obs, "hcgl": {"C_L": {"in": 2 * obs}},
                       "next": {"observation": obs + 0.25, "done": done}}, batch_size=[1, 1, 2 * T])
    (out,) = add_next_inputs(_Graph(), [full[..., :T], full[..., T:]])
    nxt = out["next", "hcgl", "C_L", "in"][0, 0, :, 0].tolist()
    want = [2.0 * (t + 1) for t in range(2 * T)]
    want[2] = 2 * (2 + 0.25)                                # terminal cycle on the done step's next state
    assert nxt[:-1] == want[:-1] and math.isnan(nxt[-1])    # the last step's next cycle was never run
    assert out.batch_size == torch.Size([1, 1, 2 * T])
