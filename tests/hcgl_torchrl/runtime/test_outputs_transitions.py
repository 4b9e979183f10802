"""Saved replay-buffer folders (``transitions/``): a truncated or same-size-corrupted file is refused
by name before anything reads it, the folder is left byte for byte as it was, and a plain
``rb.dumps`` folder without the checksum sidecar still loads (sizes checked, with a warning)."""
import hashlib
from pathlib import Path

import pytest
import torch
from tensordict import TensorDict

from hcgl_torchrl.runtime.outputs import CHECKSUMS, RunDir, UncheckedBufferWarning, load_transitions
from irl.data import Demonstrations
from irl.errors import DemonstrationError

ROOT = Path(__file__).resolve().parents[3]
R, E, T = 1, 4, 10   # 40 rows: observation [40, 2] float64 = 640 bytes, action [40, 1] float64 = 320 bytes


def _steps(R=R, E=E, T=T):
    """``[R, E, T]`` steps of one episode per env: obs = (100 e + t, -t), action = 10 obs_0, next = obs + 1."""
    t = torch.arange(T).expand(R, E, T)
    e = torch.arange(E).view(1, E, 1).expand(R, E, T)
    obs = torch.stack([100.0 * e + t, -t.double()], -1).double()
    done = (t == T - 1).unsqueeze(-1)
    return TensorDict({"observation": obs, "action": 10 * obs[..., :1], "t": t.unsqueeze(-1),
                       "next": {"observation": obs + 1, "done": done, "reward": -obs[..., :1]}},
                      batch_size=[R, E, T])


def _snapshot(folder):
    return {p.relative_to(folder).as_posix(): (p.stat().st_size, hashlib.sha256(p.read_bytes()).hexdigest())
            for p in sorted(Path(folder).rglob("*")) if p.is_file()}


@pytest.fixture
def saved(tmp_path):
    return RunDir(tmp_path).save_transitions([_steps()])


def test_a_saved_folder_loads_and_holds_the_steps(saved):
    assert (saved / CHECKSUMS).is_file()
    d = Demonstrations.from_buffer(saved)
    assert d.observation.shape == (E, T, 2)
    assert torch.equal(d.action[:, :, 0], 10 * d.observation[:, :, 0])
    assert torch.equal(d.observation[3, :, 0], 300.0 + torch.arange(T, dtype=torch.float64))


@pytest.mark.parametrize("name, size", [("action", 320), ("observation", 640)])
def test_truncated_memmap_is_refused_and_left_as_is(saved, name, size):
    f = saved / "storage" / f"{name}.memmap"
    assert f.stat().st_size == size
    f.write_bytes(f.read_bytes()[:200])
    before = _snapshot(saved)
    with pytest.raises(DemonstrationError, match=rf"storage/{name}\.memmap: 200 bytes, expected {size} "
                                                 rf"\(key '{name}'.*restore it from a copy"):
        Demonstrations.from_buffer(saved)
    assert f.stat().st_size == 200
    assert _snapshot(saved) == before   # nothing extended, zero-filled or rewritten


def test_same_size_corruption_is_caught_by_the_checksum(saved):
    f = saved / "storage" / "action.memmap"
    data = bytearray(f.read_bytes())
    data[100] ^= 0x01                     # one bit of one stored action
    f.write_bytes(bytes(data))
    before = _snapshot(saved)
    with pytest.raises(DemonstrationError, match=r"storage/action\.memmap: sha256 [0-9a-f]{16}\.\.\., expected "
                                                 r"[0-9a-f]{16}\.\.\. \(recorded in checksums\.json; same size"):
        Demonstrations.from_buffer(saved)
    assert _snapshot(saved) == before and f.read_bytes() == bytes(data)
    assert len(load_transitions(saved, checksum=False)) == R * E * T   # sizes only: loads (the caller's choice)


def test_metadata_that_disagrees_with_the_file_is_refused(saved):
    meta = saved / "storage" / "meta.json"
    (saved / CHECKSUMS).unlink(missing_ok=True)   # no sidecar: the size check alone must catch it
    meta.write_text(meta.read_text().replace('"action":{"device":"cpu","shape":[40,1]',
                                             '"action":{"device":"cpu","shape":[40,3]'))
    with pytest.raises(ValueError, match=r"action\.memmap: 320 bytes, expected 960 \(key 'action', shape \[40, 3\]"):
        load_transitions(saved)


def test_a_plain_rb_dumps_folder_without_checksum_loads_with_a_note(tmp_path):
    from torchrl.data import LazyMemmapStorage, TensorDictReplayBuffer

    flat = _steps().reshape(-1)
    flat.set("run", torch.zeros(R * E * T, 1, dtype=torch.long))
    flat.set("env", torch.arange(E).repeat_interleave(T).unsqueeze(-1))
    rb = TensorDictReplayBuffer(storage=LazyMemmapStorage(64, scratch_dir=tmp_path / "scratch"))
    rb.extend(flat)
    rb.dumps(tmp_path / "mine")
    assert not (tmp_path / "mine" / CHECKSUMS).exists()
    with pytest.warns(UncheckedBufferWarning, match="content not verified by checksum"):
        rb = load_transitions(tmp_path / "mine")
    assert len(rb) == R * E * T and torch.equal(rb[:]["action"], flat["action"])   # 40 of the 64 saved rows
    with pytest.warns(UncheckedBufferWarning):
        d = Demonstrations.from_buffer(tmp_path / "mine")
    assert d.n_trajectories == E and torch.equal(d.action[:, :, 0], 10 * d.observation[:, :, 0])
    # ... and a truncated one is still refused by the size check
    f = tmp_path / "mine" / "storage" / "action.memmap"
    f.write_bytes(f.read_bytes()[:100])
    with pytest.raises(DemonstrationError, match="100 bytes, expected 512"):
        Demonstrations.from_buffer(tmp_path / "mine")
    assert f.stat().st_size == 100


def test_irl_cli_refuses_a_truncated_action_file(tmp_path, capsys):
    from irl import cli
    from irl.experiments.generate import expert_rollouts

    td, _ = expert_rollouts("lqr", 20, seed=0, dim=2)
    data = RunDir(tmp_path / "run").save_transitions([td])
    f = data / "storage" / "action.memmap"
    full = f.stat().st_size
    f.write_bytes(f.read_bytes()[: full * 5 // 8])
    out = tmp_path / "out"
    rc = cli.main(["--data", str(data), "--features", str(ROOT / "conf/irl/features/lqr2.yaml"), "--gamma", "0.9",
                   "--policy", "diagonal", "--out", str(out)])
    err = capsys.readouterr().err
    assert rc != 0
    assert f"action.memmap: {full * 5 // 8} bytes, expected {full}" in err and len(err.strip().splitlines()) == 1
    assert not (out / "reward.json").exists() and f.stat().st_size == full * 5 // 8
