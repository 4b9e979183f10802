"""Per-run replay buffers: stratified sampling, ring overwrite, save/load across processes, clear errors."""
import json
import subprocess
import sys
from pathlib import Path

import pytest
import torch
from tensordict import TensorDict
from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer

from hcgl_torchrl.value import DQNLearner, ReplayBufferFormatError, RunReplayBuffer

ROOT = Path(__file__).resolve().parents[3]


def rows(run, start, n):
    """n rows of run ``run`` whose observation is start, start+1, ... (so rows can be recognised)."""
    v = torch.arange(start, start + n, dtype=torch.float32)
    return TensorDict({"observation": v.unsqueeze(-1).expand(n, 2).clone(), "run": torch.full((n,), run),
                       "next": {"reward": v.unsqueeze(-1)}}, [n])


def filled(R=3, cap=5, storage="tensor"):
    rb = RunReplayBuffer(R, cap, batch_size=4, seed=3, storage=storage)
    data = torch.cat([rows(0, 0, 7), rows(1, 100, 2), rows(2, 200, 4)])
    within = torch.cat([torch.arange(7), torch.arange(2), torch.arange(4)])
    rb.extend(data[torch.argsort(within, stable=True)])      # runs interleaved, each in time order
    return rb


def test_sampling_is_per_run_and_ring_keeps_the_newest():
    rb = filled()
    assert rb.counts.tolist() == [5, 2, 4] and len(rb) == 11
    s = rb.sample_runs()
    assert s.batch_size == torch.Size([3, 4])
    assert (s["run"] == torch.arange(3).unsqueeze(1)).all()
    seen = [set() for _ in range(3)]
    for _ in range(50):
        s = rb.sample_runs()
        for r in range(3):
            seen[r] |= set(s["observation"][r, :, 0].tolist())
    assert seen == [{2.0, 3.0, 4.0, 5.0, 6.0}, {100.0, 101.0}, {200.0, 201.0, 202.0, 203.0}]


@pytest.mark.parametrize("storage", ["tensor", "memmap"])
def test_fast_sample_runs_equals_torchrl_sample(storage):
    """``sample_runs`` (index_select per field) returns what TorchRL's ``sample()`` returns for the
    same generator state, reshaped ``[R, B]``: same rows, same values, same dtypes."""
    a, b = filled(storage=storage), filled(storage=storage)
    for _ in range(3):
        fast, ref = a.sample_runs(), b.sample()
        assert fast.batch_size == torch.Size([3, 4])
        for key in ref.keys(include_nested=True, leaves_only=True):
            if key == "index":
                continue
            assert fast[key].dtype == ref[key].dtype
            assert torch.equal(fast[key], ref[key].reshape(3, 4, *ref[key].shape[1:])), key


def test_sampling_before_every_run_has_data_is_an_error():
    rb = RunReplayBuffer(2, 4, batch_size=2)
    rb.extend(rows(0, 0, 3))
    with pytest.raises(RuntimeError, match=r"runs \[1\] have no transitions"):
        rb.sample()


CHILD = """
import json, sys, torch
from hcgl_torchrl.value import RunReplayBuffer
rb = RunReplayBuffer(3, 5, batch_size=4, storage=sys.argv[2])
rb.loads(sys.argv[1])
s = rb.sample_runs()
print(json.dumps({"counts": rb.counts.tolist(), "sample": s["observation"][..., 0].tolist(),
                  "rewards": sorted(rb[:len(rb._storage)]["next", "reward"][:, 0].tolist())}))
"""


@pytest.mark.parametrize("storage", ["tensor", "memmap"])
def test_save_in_one_process_load_in_another(tmp_path, storage):
    rb = filled(storage=storage)
    rb.dumps(tmp_path / "rb")
    expected_sample = rb.sample_runs()["observation"][..., 0].tolist()     # the generator state was saved too
    out = subprocess.run([sys.executable, "-c", CHILD, str(tmp_path / "rb"), storage], capture_output=True, text=True,
                         cwd=ROOT, check=True)
    got = json.loads(out.stdout.strip().splitlines()[-1])
    assert got["counts"] == [5, 2, 4]
    assert got["sample"] == expected_sample
    assert got["rewards"] == sorted(rb[:len(rb._storage)]["next", "reward"][:, 0].tolist())


def test_learner_buffer_round_trip_and_overwrite(tmp_path):
    from value_helpers import induced, transitions
    eye = torch.eye(3)
    L = DQNLearner(3, 2, n_runs=2, hidden=(4,), batch_size=2, initial_size=10, max_size=10)
    L.observe(induced(transitions(eye[[0, 1, 2, 0]], [0, 1, 1, 0], [1.0, 2.0, 3.0, 4.0], eye[[1, 2, 0, 1]],
                                  run=[0, 1, 0, 1])))
    L.save_buffer(tmp_path / "b")
    L.save_buffer(tmp_path / "b")                 # saving over an earlier save replaces it
    M = DQNLearner(3, 2, n_runs=2, hidden=(4,), batch_size=2, initial_size=10, max_size=10)
    M.load_buffer(tmp_path / "b")
    assert M.buffer.counts.tolist() == [2, 2]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["b"]


def _truncate(path: Path):
    f = path / "storage" / "observation.memmap"
    data = f.read_bytes()
    f.write_bytes(data[: len(data) // 2])


@pytest.mark.parametrize("damage, message", [
    (lambda p: _truncate(p), "truncated or corrupted: storage/observation.memmap"),
    (lambda p: (p / "writer" / "run_writer.json").unlink(), "incomplete: writer/run_writer.json is missing"),
    (lambda p: (p / "hcgl_replay.json").write_text("{"), "not valid JSON"),
    (lambda p: (p / "hcgl_replay.json").write_text(json.dumps({"format": "other/9"})), "foreign or newer"),
])
def test_damaged_folders_raise_clear_errors(tmp_path, damage, message):
    filled().dumps(tmp_path / "rb")
    damage(tmp_path / "rb")
    with pytest.raises(ReplayBufferFormatError, match=message) as e:
        RunReplayBuffer(3, 5, batch_size=4).loads(tmp_path / "rb")
    assert "save it again" in str(e.value)


def test_foreign_and_mismatched_folders_raise_clear_errors(tmp_path):
    plain = TensorDictReplayBuffer(storage=LazyTensorStorage(10))
    plain.extend(rows(0, 0, 3))
    plain.dumps(tmp_path / "torchrl")
    (tmp_path / "empty").mkdir()
    filled().dumps(tmp_path / "ours")
    fresh = lambda R=3, cap=5: RunReplayBuffer(R, cap, batch_size=4)  # noqa: E731
    with pytest.raises(ReplayBufferFormatError, match="TorchRL replay buffer not written by hcgl_torchrl"):
        fresh().loads(tmp_path / "torchrl")
    with pytest.raises(ReplayBufferFormatError, match="not a replay buffer folder"):
        fresh().loads(tmp_path / "empty")
    with pytest.raises(ReplayBufferFormatError, match="does not exist"):
        fresh().loads(tmp_path / "missing")
    with pytest.raises(ReplayBufferFormatError, match="saved with n_runs=3, capacity=5; this buffer has n_runs=2"):
        fresh(R=2).loads(tmp_path / "ours")
