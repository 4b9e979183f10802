"""runtime.state: plain-data state of live objects, loaded into objects built the same way.

Hand-built objects whose state is known: values come back, in place (a parameter keeps its identity),
sharing survives, a class's __getstate__ that returns copies is written back into the object, and a
mismatch names its path."""
import io

import pytest
import torch

from hcgl_torchrl.runtime.state import StateMismatchError, load_state, state_of


class Owned:
    """State exposed through __getstate__ as a copy (like an RNG state holder)."""

    def __init__(self):
        self.state = torch.zeros(3)

    def __getstate__(self):
        return {"state": self.state.clone()}


class Net(torch.nn.Module):
    def __init__(self, n=2):
        super().__init__()
        self.lin = torch.nn.Linear(n, 1)
        self.gen = torch.Generator().manual_seed(0)
        self.count = 0
        self.owned = Owned()
        self.shared = [self.owned]


def _roundtrip(obj):
    buf = io.BytesIO()
    torch.save(state_of(obj), buf)
    buf.seek(0)
    return torch.load(buf, weights_only=True)


def test_values_in_place_generator_sharing_and_getstate_copies():
    a = Net()
    with torch.no_grad():
        a.lin.weight.fill_(3.0)
    torch.rand(5, generator=a.gen)
    a.count, a.owned.state = 7, torch.tensor([1.0, 2.0, 3.0])
    st = _roundtrip(a)
    b = Net()
    w = b.lin.weight
    opt = torch.optim.SGD(b.parameters(), lr=0.1)
    load_state(b, st)
    assert b.lin.weight is w and torch.equal(w, torch.full((1, 2), 3.0))
    assert opt.param_groups[0]["params"][0] is w               # the optimizer still holds it
    assert torch.equal(torch.rand(4, generator=b.gen), torch.rand(4, generator=a.gen))
    assert b.count == 7 and torch.equal(b.owned.state, torch.tensor([1.0, 2.0, 3.0]))
    assert b.shared[0] is b.owned


def test_mismatch_names_the_path():
    st = _roundtrip(Net(2))
    with pytest.raises(StateMismatchError, match=r"at \._modules\['lin'\]\._parameters\['weight'\]: a parameter of shape \[1, 3\]"):
        load_state(Net(3), st)
    other = torch.nn.Module()
    with pytest.raises(StateMismatchError, match=r"at : a .*Net in the checkpoint, a torch.nn.modules.module.Module"):
        load_state(other, st)
