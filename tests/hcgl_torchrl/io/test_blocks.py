"""Block-level demonstrations (hcgl_torchrl.io.blocks): a hand-made two-level run (block_run.py) whose
C_L induced episodes are worked out by hand -- alarms at chosen steps, across environment episode
ends, a gated block, a stream that starts mid-episode -- and the saved next inputs of add_next_inputs."""
import math

import pytest
import torch
from tensordict import TensorDict

from block_run import EXPECTED, block_run, x_of
from hcgl_torchrl.io.blocks import BlockSelectionError, add_next_inputs, block_episodes, saved_blocks


def test_block_episodes_match_the_hand_trace():
    got = block_episodes(block_run(), "C_L")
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
        assert got.steps["state"][p, :L].tolist() == [x_of(e, t) for t in dec]
        assert got.steps["action"][p, :L, 0].tolist() == [1000.0 + 100 * e + t for t in dec]
        assert got.steps["next_state"][p, :L].tolist() == nxt


def test_steps_shaped_r_e_t_give_the_same_episodes():
    td = block_run()
    keep = td["env"][:, 0] == 0                          # env 0 only, as a [1, 1, 10] batch
    steps = td[keep].exclude("run", "env").reshape(1, 1, 10)
    got = block_episodes(steps, "C_L")
    assert got.episodes["length"].tolist() == [2, 3, 2] and got.n_dropped == 1


def test_unknown_block_lists_the_blocks_present():
    with pytest.raises(BlockSelectionError, match=r"block 'C_M' has no saved steps.*\['C_H', 'C_L'\]"):
        block_episodes(block_run(), "C_M")
    assert saved_blocks(block_run()) == {"C_H": False, "C_L": True}


def test_block_without_saved_alarm_is_refused():
    with pytest.raises(BlockSelectionError, match=r"block 'C_H': its alarm .* raises no alarm.*\['C_L'\]"):
        block_episodes(block_run(), "C_H")


def test_missing_next_input_names_the_key():
    with pytest.raises(BlockSelectionError, match=r"its next input \('next', 'hcgl', 'C_L', 'in'\)"):
        block_episodes(block_run().exclude(("next", "hcgl", "C_L", "in")), "C_L")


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
