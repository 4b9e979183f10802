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


@pytest.mark.parametrize("hidden", [(16, 8), (), (5, 6, 7)])
@pytest.mark.parametrize("activation", ["relu", "tanh"])
def test_hand_written_backward_equals_autograd_of_each_sequential(activation, hidden):
    """StackedMLP's fused forward/backward (one autograd node, scratch buffers) gives the gradients
    torch's autograd computes on the separate nn.Sequential nets; a no-grad forward (the target
    network) between forward and backward reuses scratch buffers without corrupting them."""
    torch.manual_seed(1)
    act = nn.ReLU if activation == "relu" else nn.Tanh
    sizes = [3, *hidden, 4]
    def net():
        layers = []
        for i, o in zip(sizes[:-1], sizes[1:]):
            layers += [nn.Linear(i, o), act()]
        return nn.Sequential(*layers[:-1])
    nets = [net() for _ in range(2)]
    stacked = StackedMLP.from_sequentials(nets, activation=activation)
    x, x2, gout = torch.randn(2, 6, 3, requires_grad=True), torch.randn(2, 6, 3), torch.randn(2, 6, 4)
    out = stacked(x)
    with torch.no_grad():
        stacked(x2 * 10)                                   # scratch reuse must not touch saved activations
    (out * gout).sum().backward()
    xr = x.detach().clone().requires_grad_(True)
    sum((net(xr[r]) * gout[r]).sum() for r, net in enumerate(nets)).backward()
    torch.testing.assert_close(x.grad, xr.grad)
    for r, net in enumerate(nets):
        lins = [m for m in net if isinstance(m, nn.Linear)]
        for k, lin in enumerate(lins):
            torch.testing.assert_close(stacked.weights[k].grad[r], lin.weight.grad.T)
            torch.testing.assert_close(stacked.biases[k].grad[r, 0], lin.bias.grad)
    stacked.zero_grad()                                     # a second backward-free forward and a second step
    (stacked(x2).sum()).backward()
    assert stacked.weights[-1].grad.abs().sum() > 0
