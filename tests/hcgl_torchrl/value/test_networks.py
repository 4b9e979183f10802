"""Stacked networks equal their per-run counterparts; the lean actor keeps QValueActor's contract."""
import pytest
import torch
from tensordict import TensorDict
from torch import nn
from torchrl.data import Categorical
from torchrl.modules import QValueActor

from hcgl_torchrl.value import LinearQ, StackedMLP
from hcgl_torchrl.value.actor import StackedQValueActor


def test_stacked_mlp_equals_each_sequential():
    torch.manual_seed(0)
    nets = [nn.Sequential(nn.Linear(4, 16), nn.ReLU(), nn.Linear(16, 8), nn.ReLU(), nn.Linear(8, 3)) for _ in range(3)]
    stacked = StackedMLP.from_sequentials(nets)
    x = torch.randn(3, 5, 7, 4)
    with torch.no_grad():
        torch.testing.assert_close(stacked(x), torch.stack([net(x[r]) for r, net in enumerate(nets)]))
        torch.testing.assert_close(stacked(x.double()), stacked(x))           # inputs are cast


def test_init_is_seeded_and_like_nn_linear():
    a, b = StackedMLP(2, 4, 3, (300,), seed=1), StackedMLP(2, 4, 3, (300,), seed=1)
    assert all(torch.equal(p, q) for p, q in zip(a.parameters(), b.parameters()))
    assert not torch.equal(a.weights[0][0], a.weights[0][1])                  # runs get their own draws
    with torch.no_grad():
        assert float(a.weights[0].abs().max()) <= 0.5 and float(a.weights[1].abs().max()) <= 300 ** -0.5


def test_run_dimension_is_checked():
    with pytest.raises(ValueError, match=r"no leading run dimension of size 3"):
        StackedMLP(3, 4, 2, (8,))(torch.randn(2, 4))
    assert StackedMLP(1, 4, 2, (8,))(torch.randn(4)).shape == (2,)           # R = 1 takes any shape
    with pytest.raises(ValueError, match="n_features = 5"):
        LinearQ(1, 5, 2)(torch.randn(3, 4))


def test_lean_actor_writes_what_qvalueactor_writes():
    net = StackedMLP(2, 4, 5, (8,), seed=3)
    td = TensorDict({"observation": torch.randn(2, 6, 4)}, [2, 6])
    ours = StackedQValueActor(net)(td.clone())
    ref = QValueActor(net, in_keys=["observation"], spec=Categorical(5), action_space="categorical")(td.clone())
    for k in ("action_value", "action", "chosen_action_value"):
        assert ours[k].shape == ref[k].shape and ours[k].dtype == ref[k].dtype
        torch.testing.assert_close(ours[k], ref[k])
