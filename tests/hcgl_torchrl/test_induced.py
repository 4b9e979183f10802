"""Induced transitions and episodes extracted from collected batches equal hand-computed ones."""
import pytest
import torch
from torchrl.collectors import Collector
from torchrl.envs.utils import step_mdp

from block_run import two_level_graph as graph


# x_t = t within each env episode (horizon 7: the step at t = 6 is truncated, x restarts at 0 at t = 7)
EXPECTED_CL = dict(  # one env episode; the second repeats it 7 steps later
    t=[0, 1, 3, 4, 6], reward=[2, 4, 8, 10, 14], n_steps=[1, 1, 1, 1, 1],
    local_terminal=[0, 1, 0, 1, 0], truncated=[0, 0, 0, 0, 1], step=[0, 1, 0, 1, 0], episode=[0, 0, 1, 1, 2],
    state=[0, 1, 3, 4, 6], next_state=[1, 2, 4, 5, 7])
EXPECTED_CH = dict(
    t=[0, 3, 6], reward=[1 + .5 * 2 + .25 * 3, 4 + .5 * 5 + .25 * 6, 7], n_steps=[3, 3, 1],
    truncated=[0, 0, 1], step=[0, 1, 2], episode=[0, 0, 0], state=[0, 3, 6], action=[0, 30, 60])


def _check(tr, expected, shift=0, ep_shift=0):
    for k, v in expected.items():
        got = tr[k].reshape(len(tr), -1)[:, 0].tolist() if tr[k].ndim > 1 else tr[k].tolist()
        if k == "t":
            v = [x + shift for x in v]
        if k == "episode":
            v = [x + ep_shift for x in v]
        assert got == pytest.approx(v), k


def _rollout(tiny_env, steps, split=None):
    env = tiny_env([0.0], horizon=7)
    pol = graph().compile(env=env)
    tenv = pol.wrap_env(env)
    if split is None:
        return pol, [tenv.rollout(steps, pol, break_when_any_done=False)]
    a = tenv.rollout(split, pol, break_when_any_done=False)
    b = tenv.rollout(steps - split, pol, break_when_any_done=False, auto_reset=False,
                     tensordict=step_mdp(a[..., -1]))
    return pol, [a, b]


@pytest.mark.parametrize("split", [None, 6, 2, 11])
def test_transitions_and_returns_by_hand(tiny_env, split):
    pol, batches = _rollout(tiny_env, 14, split)
    outs = [pol.induced(b) for b in batches]
    cl = torch.cat([o["C_L"].transitions for o in outs])
    ch = torch.cat([o["C_H"].transitions for o in outs])
    assert len(cl) == 10 and len(ch) == 6
    _check(cl[:5], EXPECTED_CL)
    _check(cl[5:], EXPECTED_CL, shift=7, ep_shift=3)
    _check(ch[:3], EXPECTED_CH)
    _check(ch[3:], EXPECTED_CH, shift=7, ep_shift=1)
    assert not ch["local_terminal"].any() and not ch["terminated"].any()
    ep_l = torch.cat([o["C_L"].episodes for o in outs])
    assert ep_l["return"].tolist() == [6, 18, 14, 6, 18, 14] and ep_l["length"].tolist() == [2, 2, 1] * 2
    assert ep_l["local_terminal"].tolist() == [True, True, False] * 2
    assert ep_l["truncated"].tolist() == [False, False, True] * 2
    ep_h = torch.cat([o["C_H"].episodes for o in outs])
    assert ep_h["return"].tolist() == pytest.approx([17.75, 17.75]) and ep_h["length"].tolist() == [3, 3]


def test_discounted_episode_return(tiny_env):
    pol, (batch,) = _rollout(tiny_env, 7)
    pol.block("C_L").gamma = 0.5
    ep = pol.induced(batch)["C_L"].episodes
    assert ep["return"].tolist() == [2 + 0.5 * 4, 8 + 0.5 * 10, 14]


def test_collector_batches_match_rollout(tiny_env):
    env = tiny_env([0.0, 3.0], horizon=7)
    pol = graph().compile(env=env)
    ref = pol.induced(pol.wrap_env(env).rollout(30, pol, break_when_any_done=False))
    pol.reset_induced()
    col = Collector(pol.wrap_env(env), pol, frames_per_batch=10, total_frames=60,
                    auto_register_policy_transforms=False)
    got = {"C_L": [], "C_H": []}
    for batch in col:
        for n, d in pol.induced(batch).items():
            got[n].append(d.transitions)
    col.shutdown()
    for n in got:
        tr = torch.cat(got[n])
        order = torch.argsort(tr["batch_index"][:, -1] * 1000 + tr["t"])  # env index of [1, E]
        tr, r = tr[order], ref[n].transitions
        for k in ("t", "state", "action", "reward", "next_state", "n_steps", "local_terminal", "truncated"):
            torch.testing.assert_close(tr[k], r[k], msg=f"{n}.{k}")


class Recorder:
    """A recording fake learner (the learner protocol: observe(data) -> stats or None)."""

    def __init__(self):
        self.seen = []

    def observe(self, data):
        self.seen.append(data)
        return {"episodes": data.n_episodes}


def test_learn_feeds_learners_only_when_learning(tiny_env):
    g = graph()
    rec_h, rec_l = Recorder(), Recorder()
    g.blocks["C_H"].learner, g.blocks["C_L"].learner = rec_h, rec_l
    env = tiny_env([0.0], horizon=7)
    pol = g.compile(env=env)
    tenv = pol.wrap_env(env)
    stats = pol.learn(tenv.rollout(14, pol, break_when_any_done=False))
    assert stats == {"C_H": {"episodes": 2}, "C_L": {"episodes": 6}}
    assert rec_l.seen[0].transitions["reward"].squeeze(-1).tolist()[:5] == [2, 4, 8, 10, 14]
    pol.block("C_L").frozen = True
    pol.learn(tenv.rollout(7, pol, break_when_any_done=False))
    assert len(rec_l.seen) == 1 and len(rec_h.seen) == 2
    pol.eval()
    pol.learn(tenv.rollout(7, pol, break_when_any_done=False))
    assert len(rec_h.seen) == 2


def test_reset_induced_drops_learners_unfinished_episodes(tiny_env):
    """Episode ids restart with fresh extractors: stale partial episodes must not mix with new ones."""
    from hcgl_torchrl.learners import GPOMDP, FixedStep
    from hcgl_torchrl.policies import GaussianPolicy

    g = graph()
    pol_h = GaussianPolicy(1, 1, std=1.0, n_runs=1, seed=0)
    g.blocks["C_H"].policy = pol_h
    g.blocks["C_H"].learner = GPOMDP(pol_h, n_episodes=5, step=FixedStep(0.0))
    env = tiny_env([[0.0]], horizon=7)  # [R, E] = [1, 1]
    pol = g.compile(env=env)
    tenv = pol.wrap_env(env)
    pol.learn(tenv.rollout(12, pol, break_when_any_done=False))   # one episode done, one half-way
    buf = pol.block("C_H").learner.buffer
    assert buf.counts().tolist() == [1] and buf.n_transitions == 3 + 1
    pol.reset_induced()
    assert buf.counts().tolist() == [1] and buf.n_transitions == 3   # only the complete episode's


def test_induced_twice_on_the_same_batch_is_refused(tiny_env):
    """A second call continues the first one's episodes, so the same batch again is an error;
    after reset_induced() it is read from scratch and gives the same transitions."""
    from hcgl_torchrl import ACTION, REWARD, STATE, ControlBlock, ControlGraph

    g = ControlGraph()
    g.add("C", ControlBlock(lambda x: torch.ones_like(x), horizon=2)).data(STATE, "C").data("C", ACTION)
    g.reward(REWARD, "C")
    env = tiny_env([0.0])
    pol = g.compile(env=env)
    batch = pol.wrap_env(env).rollout(7, pol)
    first = pol.induced(batch)["C"].transitions
    with pytest.raises(ValueError, match=r"already consumed.*reset_induced\(\)"):
        pol.induced(batch)
    pol.reset_induced()
    again = pol.induced(batch)["C"].transitions
    # horizon 2 on x_t = t: transitions start at 0, 1 (episode 1 ends at 2), 3, 4 (ends at 5)
    assert first["state"].squeeze(-1).tolist() == again["state"].squeeze(-1).tolist() == [0, 1, 3, 4]


def test_graph_pickles_after_induced(tiny_env, tmp_path):
    """Checkpoints pickle the agent mid-run: the record of the last consumed batch must not break it,
    and the pending (unfinished) transitions must survive the round trip."""
    import cloudpickle

    from hcgl_torchrl import ACTION, REWARD, STATE, ControlBlock, ControlGraph

    g = ControlGraph()
    g.add("C", ControlBlock(lambda x: torch.ones_like(x), horizon=3)).data(STATE, "C").data("C", ACTION)
    g.reward(REWARD, "C")
    env = tiny_env([0.0])
    pol = g.compile(env=env)
    tenv = pol.wrap_env(env)
    batch = tenv.rollout(8, pol, break_when_any_done=False)
    pol.induced(batch[..., :4])
    torch.save(pol, tmp_path / "g.pt", pickle_module=cloudpickle)
    back = torch.load(tmp_path / "g.pt", weights_only=False)
    # horizon 3 on x_t = t: transitions start at 0, 1, 2 (ends at 3), 4, 5, 6 (ends at 7); the first
    # call emitted 0, 1, 2; the rest comes from the second half, in the original and in the copy
    for p in (pol, back):
        assert p.induced(batch[..., 4:])["C"].transitions["state"].squeeze(-1).tolist() == [4, 5, 6]
