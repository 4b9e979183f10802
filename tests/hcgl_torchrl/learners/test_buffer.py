"""EpisodeBuffer: which complete episodes make which batch, checked against a layout written out by hand."""
import torch
from tensordict import TensorDict

from hcgl_torchrl.induced import InducedData
from hcgl_torchrl.learners.buffer import EpisodeBuffer

# (run, env, episode id, rewards of its transitions, complete?) in arrival order of the completions
EPISODES = [
    (0, 0, 0, [1.0], True),
    (1, 0, 0, [10.0, 20.0], True),
    (0, 1, 0, [2.0, 3.0], True),
    (0, 0, 1, [4.0], True),
    (1, 1, 0, [30.0], True),
    (0, 1, 1, [5.0, 6.0, 7.0], True),
    (0, 0, 2, [8.0], True),
    (1, 0, 1, [40.0], True),
    (0, 1, 2, [9.0], False),            # still running: stays
]
MISSING = (1, 1, 1, [50.0, 60.0])       # completed, but its first transition was never seen: dropped


def _data():
    tr, ep = [], []
    for run, env, e, rewards, done in EPISODES:
        tr += [(run, env, e, k, r) for k, r in enumerate(rewards)]
        if done:
            ep.append((run, env, e, len(rewards)))
    run, env, e, rewards = MISSING
    tr.append((run, env, e, 1, rewards[1]))
    ep.append((run, env, e, len(rewards)))
    t = torch.tensor([x[:4] for x in tr])
    transitions = TensorDict({
        "batch_index": t[:, :2], "run": t[:, 0], "episode": t[:, 2], "step": t[:, 3],
        "reward": torch.tensor([[x[4]] for x in tr], dtype=torch.float64),
        "n_steps": torch.ones(len(tr), dtype=torch.long)}, batch_size=[len(tr)])
    e = torch.tensor(ep)
    episodes = TensorDict({"batch_index": e[:, :2], "run": e[:, 0], "episode": e[:, 2], "length": e[:, 3]},
                          batch_size=[len(ep)])
    return InducedData("C", transitions, episodes)


def _buffer():
    b = EpisodeBuffer(n_runs=2, n_episodes=2, gamma=1.0)
    d = _data()
    b.add(d, {"r": d.transitions["reward"]})
    return b


def test_pop_all_batches_by_hand():
    batches = _buffer().pop_all()
    # run 0's complete episodes in arrival order: returns 1, 5, 4, 18, 8; run 1's: 30, 30, 40 (MISSING dropped)
    assert len(batches) == 2
    assert batches[0].ready.tolist() == [True, True]
    assert batches[0].returns.tolist() == [[1.0, 5.0], [30.0, 30.0]]
    assert batches[0].length.tolist() == [[1, 2], [2, 1]]
    assert batches[1].ready.tolist() == [True, False]
    assert batches[1].returns[0].tolist() == [4.0, 18.0]
    assert batches[1].length[0].tolist() == [1, 3]
    assert batches[1].fields["r"][0, 1, :, 0].tolist() == [5.0, 6.0, 7.0]


def test_pop_all_equals_popping_one_by_one_and_keeps_the_rest():
    a, b = _buffer(), _buffer()
    together = a.pop_all()
    one_by_one = []
    while (x := b.pop()) is not None:
        one_by_one.append(x)
    assert len(together) == len(one_by_one) == 2
    for x, y in zip(together, one_by_one):
        assert torch.equal(x.ready, y.ready) and torch.equal(x.mask, y.mask)
        assert torch.equal(x.reward, y.reward) and torch.equal(x.fields["r"], y.fields["r"])
    # left: run 0's episode (0, 2) (return 8), run 1's (0, 1) (return 40), and the running one's transition
    assert a.counts().tolist() == b.counts().tolist() == [1, 1]
    assert a.n_transitions == b.n_transitions == 3
    assert a.pop_all(limit=1) == [] and a.n_transitions == 3


def test_transitions_arriving_in_pieces_give_the_same_batches():
    """Transitions in three adds (pops in between find nothing and keep everything), the completions with
    the last: the batches of the hand layout above."""
    d = _data()
    tr, ep = d.transitions, d.episodes
    b = EpisodeBuffer(n_runs=2, n_episodes=2, gamma=1.0)
    cuts = [0, 4, 9, len(tr)]
    for i, (a, z) in enumerate(zip(cuts[:-1], cuts[1:])):
        last = i == len(cuts) - 2
        piece = InducedData("C", tr[a:z], ep if last else ep[:0])
        b.add(piece, {"r": piece.transitions["reward"]})
        if not last:
            assert b.pop_all() == [] and b.n_transitions == z
    batches = b.pop_all()
    assert [x.returns.tolist() for x in batches] == [[[1.0, 5.0], [30.0, 30.0]], [[4.0, 18.0], [0.0, 0.0]]]
    assert batches[1].fields["r"][0, 1, :, 0].tolist() == [5.0, 6.0, 7.0]
    assert b.counts().tolist() == [1, 1] and b.n_transitions == 3


def test_wide_fields_land_in_the_hand_layout():
    """A wide per-transition field (as GPOMDP's scores over tile features) is read straight into the
    dense layout: each transition's row at (run, its episode's slot, its step), zero elsewhere, checked
    against the hand layout of EPISODES placed one row at a time."""
    d = _data()
    M = len(d.transitions)
    wide = torch.randn(M, 37, generator=torch.Generator().manual_seed(0), dtype=torch.float64)
    b = EpisodeBuffer(n_runs=2, n_episodes=2, gamma=1.0)
    b.add(d, {"w": wide, "r": d.transitions["reward"]})
    batches = b.pop_all()
    # slots of the hand layout: batch -> run -> the (env, episode) of each slot, in arrival order
    slots = [{0: [(0, 0), (1, 0)], 1: [(0, 0), (1, 0)]}, {0: [(0, 1), (1, 1)], 1: []}]
    row = {(int(r), int(e), int(ep), int(s)): i for i, (r, e, ep, s) in enumerate(zip(
        d.transitions["run"], d.transitions["batch_index"][:, 1], d.transitions["episode"], d.transitions["step"]))}
    for batch, layout in zip(batches, slots):
        expected = torch.zeros_like(batch.fields["w"])
        for run, eps in layout.items():
            for i, (env, ep) in enumerate(eps):
                for (r, e, p, s), m in row.items():
                    if (r, e, p) == (run, env, ep):
                        expected[run, i, s] = wide[m]
        assert torch.equal(batch.fields["w"], expected)
        assert torch.equal(batch.fields["r"][..., 0], batch.reward)
