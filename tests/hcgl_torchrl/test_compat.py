"""hcgl_torchrl._compat: the version check picks the path, and the fast private path and the stock
fallback give the same values (each also checked against a closed form or a hand-written trace)."""
import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch
from tensordict import TensorDict

from hcgl_torchrl import _compat as compat
from hcgl_torchrl.value import RunReplayBuffer, StackedMLP

ROOT = Path(__file__).resolve().parents[2]
OK = {"torch": "2.13.0+cpu", "torchrl": "0.14.1", "tensordict": "0.14.3"}


def both(fn):
    """``fn()`` on the fast path, then on the stock path."""
    if not compat.fast():
        pytest.skip("the fast path is off here (untested versions or HCGL_COMPAT=stock)")
    fast = fn()
    with compat.stock_path():
        assert not compat.fast()
        stock = fn()
    assert compat.fast()
    return fast, stock


# ---------------------------------------------------------------------- selection
@pytest.mark.parametrize("versions, fast, differ", [
    (OK, True, []),
    ({**OK, "torch": "2.13.1+cu126"}, True, []),              # any 2.13 patch release / build
    ({**OK, "torch": "2.14.0"}, False, ["torch 2.14.0 (tested 2.13)"]),
    ({**OK, "torchrl": "0.14.2"}, False, ["torchrl 0.14.2 (tested 0.14.1)"]),
    ({**OK, "tensordict": "0.15.0rc1"}, False, ["tensordict 0.15.0rc1 (tested 0.14.3)"]),
    ({**OK, "torchrl": None}, False, ["torchrl None (tested 0.14.1)"]),
])
def test_auto_takes_the_fast_path_only_on_the_tested_versions(versions, fast, differ):
    assert compat.select_fast("auto", versions) == (fast, differ)


def test_stock_mode_wins_and_a_bad_mode_names_the_variable():
    assert compat.select_fast("stock", OK) == (False, [])
    with pytest.raises(ValueError, match="HCGL_COMPAT='fats' is not a mode; set it to one of"):
        compat.select_fast("fats", OK)


def test_env_var_forces_the_stock_path_and_leaves_malloc_alone():
    code = ("from hcgl_torchrl import _compat as c; from hcgl_torchrl.value.memory import keep_freed_memory; "
            "print(c.mode(), c.fast(), keep_freed_memory())")
    env = {**os.environ, "HCGL_COMPAT": "stock", "HCGL_KEEP_FREED_MEMORY": "1"}
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, env=env, capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == ["stock", "False", "False"]


# ---------------------------------------------------------------------- networks
def test_fused_kernels_match_their_closed_forms_on_both_paths():
    g0 = torch.Generator().manual_seed(0)
    h, b = torch.randn(2, 5, 3, generator=g0), torch.randn(2, 1, 3, generator=g0)
    g, y = torch.randn(2, 5, 3, generator=g0), torch.randn(2, 5, 3, generator=g0)
    y[0, 0, 0] = 0.0                                      # the ReLU derivative at 0 is 0
    relu = torch.clamp(h + b, min=0)
    relu_grad = torch.where(y > 0, g, torch.zeros_like(g))
    tanh_grad = g * (1 - y * y)

    def run():
        return (compat.add_relu_(h.clone(), b), compat.relu_grad_(g.clone(), y), compat.tanh_grad_(g.clone(), y))

    for out in both(run):
        assert torch.equal(out[0], relu) and torch.equal(out[1], relu_grad)
        torch.testing.assert_close(out[2], tanh_grad, rtol=1e-6, atol=1e-7)


@pytest.mark.parametrize("activation", ["relu", "tanh"])
def test_stacked_mlp_forward_and_gradients_agree(activation):
    x = torch.randn(3, 7, 4, generator=torch.Generator().manual_seed(1))

    def run():
        net = StackedMLP(3, 4, 2, hidden=(6, 5), activation=activation, seed=2)
        with torch.no_grad():
            q0 = net(x)
        q = net(x)
        (q * torch.arange(1.0, 3.0)).sum().backward()
        return [q0, q.detach()] + [p.grad for p in net.parameters()]

    fast, stock = both(run)
    for a, s in zip(fast, stock):
        torch.testing.assert_close(a, s, rtol=1e-6, atol=1e-6)


# ---------------------------------------------------------------------- actor
def test_greedy_categorical_by_hand_on_both_paths():
    q = torch.tensor([[[1.0, 3.0, 2.0], [5.0, 0.0, -1.0]]])            # [1, 2, 3]
    for a, chosen in both(lambda: compat.greedy_categorical(q)):
        assert a.dtype == torch.long and a.tolist() == [[1, 0]]
        assert chosen.tolist() == [[[3.0], [5.0]]]


# ---------------------------------------------------------------------- replay
def rows(run, values):
    v = torch.tensor(values, dtype=torch.float32)
    return TensorDict({"observation": v.unsqueeze(-1).expand(len(values), 2).clone(),
                       "run": torch.full((len(values),), run), "next": {"reward": v.unsqueeze(-1)}}, [len(values)])


def filled(storage):
    """R = 2, capacity 3: run 0 gets 0..4 (the ring keeps 3, 4, 2 at positions 0, 1, 2), run 1 gets 10, 11."""
    rb = RunReplayBuffer(2, 3, batch_size=4, seed=5, storage=storage)
    rb.extend(torch.cat([rows(0, [0.0, 1.0]), rows(1, [10.0])]))
    rb.extend(torch.cat([rows(1, [11.0]), rows(0, [2.0, 3.0, 4.0])]))
    return rb


@pytest.mark.parametrize("storage", ["tensor", "memmap"])
def test_replay_rows_and_samples_agree(storage):
    def run():
        rb = filled(storage)
        held = rb.storage.get(torch.tensor([0, 1, 2, 3, 4]))["observation"][:, 0]
        return held, [rb.sample_runs() for _ in range(3)]

    (held_f, s_f), (held_s, s_s) = both(run)
    assert held_f.tolist() == held_s.tolist() == [3.0, 4.0, 2.0, 10.0, 11.0]
    for a, b in zip(s_f, s_s):
        assert a.batch_size == b.batch_size == torch.Size([2, 4])
        assert set(a["observation"][0, :, 0].tolist()) <= {2.0, 3.0, 4.0}
        assert set(a["observation"][1, :, 0].tolist()) <= {10.0, 11.0}
        for key in a.keys(include_nested=True, leaves_only=True):
            assert a[key].dtype == b[key].dtype and torch.equal(a[key], b[key]), key


def test_rows_past_the_storage_length_are_readable_after_empty():
    """After ``empty()`` run 1's first row goes to row 3 (its segment), past the 0-length storage."""
    def run():
        rb = filled("tensor")
        rb.empty()
        rb.extend(rows(1, [20.0]))
        return rb.counts.tolist(), rb.storage.get(torch.tensor([3]))["observation"][0, 0].item()

    assert both(run) == (([0, 1], 20.0), ([0, 1], 20.0))


def test_a_buffer_saved_on_the_fast_path_loads_on_the_stock_path(tmp_path):
    if not compat.fast():
        pytest.skip("the fast path is off here")
    src, ref = filled("tensor"), filled("tensor")
    src.dumps(tmp_path / "rb")
    with compat.stock_path():
        dst = RunReplayBuffer(2, 3, batch_size=4, seed=5)
        dst.loads(tmp_path / "rb")
        assert dst.counts.tolist() == [3, 2]
        got = dst.sample_runs()
        dst.extend(rows(1, [12.0]))                        # run 1's third slot (row 5)
        assert dst.storage.get(torch.tensor([5]))["observation"][0, 0].item() == 12.0
    want = ref.sample_runs()
    for key in want.keys(include_nested=True, leaves_only=True):
        assert torch.equal(got[key], want[key]), key


# ---------------------------------------------------------------------- tensordict reads / writes (control cycle)
def test_td_get_and_td_set_agree_with_the_public_calls_on_both_paths():
    def run():
        td = TensorDict({"a": torch.zeros(2, 1), ("h", "x", "y"): torch.ones(2, 3)}, batch_size=[2])
        compat.td_set(td, "a", torch.full((2, 1), 4.0))                 # replace a flat entry
        compat.td_set(td, ("h", "x", "z"), torch.arange(2.0))            # a new leaf in an existing sub-td
        compat.td_set(td, ("n", "m"), torch.tensor([True, False]))       # a new sub-td
        got = [compat.td_get(td, k) for k in ("a", ("h", "x", "y"), ("h", "x", "z"), ("n", "m"))]
        missing = [compat.td_get(td, "nope"), compat.td_get(td, ("h", "nope")), compat.td_get(td, "nope", 7)]
        return td, got, missing
    (fast_td, fast, fmiss), (stock_td, stock, smiss) = both(run)
    assert fmiss == smiss == [None, None, 7]
    assert fast[0].tolist() == [[4.0], [4.0]] and fast[2].tolist() == [0.0, 1.0] and fast[3].tolist() == [True, False]
    assert fast[1].tolist() == [[1.0] * 3] * 2
    assert set(fast_td.keys(True, True)) == set(stock_td.keys(True, True)) == {"a", ("h", "x", "y"), ("h", "x", "z"), ("n", "m")}
    for f, s in zip(fast, stock):
        assert torch.equal(f, s)
    assert fast_td["h", "x"].batch_size == stock_td["h", "x"].batch_size == torch.Size([2])
