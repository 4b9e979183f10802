"""EpisodeTracker: discounted returns and lengths of episodes, across batch boundaries, by hand."""
import pytest
import torch
from tensordict import TensorDict

from hcgl_torchrl.runtime.episodes import EpisodeTracker


def _batch(rewards, dones):
    r = torch.tensor(rewards, dtype=torch.float32).unsqueeze(-1)
    d = torch.tensor(dones, dtype=torch.bool).unsqueeze(-1)
    return TensorDict({"next": {"reward": r, "done": d}}, batch_size=r.shape[:-1])


def test_returns_across_batches():
    tr = EpisodeTracker([2, 1], gamma=0.5)
    # run 0: episode A = rewards 1, 2, 4 (ends in batch 2), then B = 8 (ends) ; run 1: one episode 1..5
    tr.update(_batch([[[1, 2]], [[1, 1]]], [[[0, 0]], [[0, 0]]]))
    tr.update(_batch([[[4, 8, 1]], [[1, 1, 1]]], [[[1, 1, 0]], [[0, 0, 1]]]))
    assert tr.returns[0] == pytest.approx([1 + 0.5 * 2 + 0.25 * 4, 8])
    assert tr.lengths[0] == [3, 1]
    assert tr.returns[1] == pytest.approx([1 + .5 + .25 + .125 + .0625])
    assert tr.lengths[1] == [5]
    tr.update(_batch([[[2, 2]], [[3, 3]]], [[[1, 0]], [[1, 1]]]))
    assert tr.returns[0][-1] == pytest.approx(1 + 0.5 * 2)   # open 1 from the previous batch, then 2
    assert tr.returns[1][1:] == pytest.approx([3, 3])
    J, L = tr.summary(2)
    assert J.tolist() == pytest.approx([(3.0 + 8) / 2, (1.9375 + 3) / 2]) and L.tolist() == [2.0, 3.0]
    with pytest.raises(RuntimeError, match="fewer than 5"):
        tr.summary(5)


def test_summary_takes_episodes_in_start_order():
    # one run, two envs, gamma 1: env 0 has 1-step episodes of reward +1; env 1 one 4-step episode of
    # reward -1 per step, starting at step 0.  The first two episodes to *end* are env 0's (J = 1,
    # L = 1); the first two to *start* are env 0's first (step 0) and env 1's (step 0, env index 1):
    # J = (1 - 4) / 2 = -1.5, L = (1 + 4) / 2 = 2.5, known only once env 1's episode has ended.
    tr = EpisodeTracker([1, 2], gamma=1.0)
    tr.update(_batch([[[1, 1], [-1, -1]]], [[[1, 1], [0, 0]]]))          # steps 0, 1
    assert tr.counts().tolist() == [2] and not tr.first_started_done(2)
    assert tr.summary(2, order="end")[0].tolist() == [1.0]
    with pytest.raises(RuntimeError, match="not all ended"):
        tr.summary(2)
    tr.update(_batch([[[1, 1], [-1, -1]]], [[[1, 1], [0, 1]]]))          # steps 2, 3
    assert tr.first_started_done(2) and tr.first_started_done(5) and not tr.first_started_done(6)
    J, L = tr.summary(2)
    assert J.tolist() == [-1.5] and L.tolist() == [2.5]
    J, L = tr.summary(3)                                                  # + env 0's step-1 episode
    assert tr.picked(3) == ([[1.0, -4.0, 1.0]], [[1, 4, 1]])             # the episodes themselves
    assert tr.picked(3, order="end") == ([[1.0, 1.0, 1.0]], [[1, 1, 1]])
    assert J.tolist() == pytest.approx([-2 / 3]) and L.tolist() == pytest.approx([2.0])
    with pytest.raises(ValueError, match="order"):
        tr.summary(2, order="middle")


def test_overlay_reads_curves(tmp_path):
    from hcgl_torchrl.runtime.overlay import overlay, read_curve

    d = tmp_path / "run"
    d.mkdir()
    (d / "metrics.csv").write_text("run,epoch,J,L\n0,0,-10,5\n1,0,-20,7\n0,1,-4,5\n1,1,-6,5\n")
    epochs, mean, half = read_curve(d)
    assert epochs == [0, 1] and mean == [-15.0, -5.0]
    assert half[0] == pytest.approx(12.7062 * (50 ** 0.5) / 2 ** 0.5, rel=1e-5)  # t_{0.975,1}, sd sqrt(50)
    with pytest.raises(ValueError, match="no column 'X'"):
        read_curve(d, "X")
    out = overlay([d, d], tmp_path / "o.png", labels=["a", "b"])
    assert (tmp_path / "o.png").stat().st_size > 1000
