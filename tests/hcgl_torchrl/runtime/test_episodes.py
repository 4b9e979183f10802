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


def test_overlay_reads_curves(tmp_path):
    from hcgl_torchrl.runtime.overlay import overlay, read_curve

    d = tmp_path / "run"
    d.mkdir()
    (d / "metrics.csv").write_text("run,epoch,J,L\n0,0,-10,5\n1,0,-20,7\n0,1,-4,5\n1,1,-6,5\n")
    epochs, mean, half = read_curve(d)
    assert epochs == [0, 1] and mean == [-15.0, -5.0]
    assert half[0] == pytest.approx(1.96 * (50 ** 0.5) / 2 ** 0.5)   # sd of (-10, -20) = sqrt(50)
    with pytest.raises(ValueError, match="no column 'X'"):
        read_curve(d, "X")
    out = overlay([d, d], tmp_path / "o.png", labels=["a", "b"])
    assert (tmp_path / "o.png").stat().st_size > 1000
