"""Block-level demonstrations (hcgl_torchrl.io.blocks): a hand-made two-level run (block_run.py) whose
C_L induced episodes are worked out by hand -- alarms at chosen steps, across environment episode
ends, a gated block, a stream that starts mid-episode -- and the saved next inputs of add_next_inputs."""
import pytest
import torch
from tensordict import TensorDict

from block_run import EXPECTED, block_run, two_level_graph, x_of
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
    want[-1] = 2 * (2 * T - 1 + 0.25)                       # and on the last step's (never run)
    assert nxt == want
    assert out.batch_size == torch.Size([1, 1, 2 * T])


def test_a_real_graphs_rollout_gives_the_learners_induced_episodes(tiny_env):
    """x' = x + 1 from x0 = 0 and 10, env horizon 7: C_L's episodes are its decisions t = (0, 1), (3, 4)
    (alarm at t 2 and 5) and (6,) (truncated; next state from the terminal cycle), with next states
    x = t + 1 -- and the same transitions as hcgl_torchrl.induced extracts for the learners."""
    from torchrl.envs.utils import step_mdp

    env = tiny_env([0.0, 10.0], horizon=7)
    pol = two_level_graph().compile(env=env)
    tenv = pol.wrap_env(env)
    a = tenv.rollout(9, pol, break_when_any_done=False)             # two batches: an episode straddles them
    b = tenv.rollout(7, pol, break_when_any_done=False, auto_reset=False, tensordict=step_mdp(a[..., -1]))
    (steps,) = add_next_inputs(pol, [a, b])
    got = block_episodes(steps, "C_L")
    assert got.episodes["length"].tolist() == [2, 2, 1, 2, 2, 1] * 2 and got.n_dropped == 2   # t 14, 15: cut
    x0 = got.episodes["env"].repeat_interleave(got.episodes["length"]).double() * 10.0
    m = got.steps["mask"]
    assert (got.steps["state"][m][:, 0] - x0).tolist() == [0, 1, 3, 4, 6] * 4
    assert (got.steps["next_state"][m][:, 0] - x0).tolist() == [1, 2, 4, 5, 7] * 4
    flat_envs = block_episodes(steps[0], "C_L")                     # [E, T] steps: one stream per env
    assert torch.equal(flat_envs.steps["next_state"], got.steps["next_state"])
    ind = [pol.induced(bb)["C_L"] for bb in (a, b)]
    tr = torch.cat([i.transitions for i in ind])
    full = torch.cat([i.episodes for i in ind])
    whole = {(int(r[-1]), int(e)) for r, e in zip(full["batch_index"], full["episode"])}
    keep = torch.tensor([(int(r[-1]), int(e)) in whole for r, e in zip(tr["batch_index"], tr["episode"])])
    tr = tr[keep]
    tr = tr[torch.argsort(tr["batch_index"][:, -1] * 1000 + tr["t"], stable=True)]
    for mine, theirs in (("state", "state"), ("action", "action"), ("next_state", "next_state")):
        assert torch.equal(got.steps[mine][m], tr[theirs].to(got.steps[mine].dtype)), mine
