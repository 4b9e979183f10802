"""The ``transitions/`` folder format (hcgl_torchrl.io.transitions): rows laid out as written by hand,
a truncated or same-size-corrupted file refused by name before anything reads it (the folder left byte
for byte as it was), a plain ``rb.dumps`` folder without the checksum sidecar still loading (sizes
checked, with a warning), and the write itself atomic."""
import hashlib
import json
from pathlib import Path

import pytest
import torch
from tensordict import TensorDict

from hcgl_torchrl.io.transitions import (CHECKSUMS, SLEEP_BEFORE_RENAME, BufferIntegrityError, UncheckedBufferWarning,
                                         buffer_checksums, check_buffer_folder, flatten_steps, load_transitions,
                                         read_transitions, remove_stray, save_transitions, stray_folder,
                                         write_transitions)

R, E, T = 1, 4, 10   # 40 rows: observation [40, 2] float64 = 640 bytes, action [40, 1] float64 = 320 bytes


def _steps(R=R, E=E, T=T):
    """``[R, E, T]`` steps of one episode per env: obs = (1000 r + 100 e + t, -t), action = 10 obs_0,
    next = obs + 1."""
    t = torch.arange(T).expand(R, E, T)
    e = torch.arange(E).view(1, E, 1).expand(R, E, T)
    r = torch.arange(R).view(R, 1, 1).expand(R, E, T)
    obs = torch.stack([1000.0 * r + 100.0 * e + t, -t.double()], -1).double()
    done = (t == T - 1).unsqueeze(-1)
    return TensorDict({"observation": obs, "action": 10 * obs[..., :1], "t": t.unsqueeze(-1),
                       "next": {"observation": obs + 1, "done": done, "reward": -obs[..., :1]}},
                      batch_size=[R, E, T])


def _snapshot(folder):
    return {p.relative_to(folder).as_posix(): (p.stat().st_size, hashlib.sha256(p.read_bytes()).hexdigest())
            for p in sorted(Path(folder).rglob("*")) if p.is_file()}


@pytest.fixture
def saved(tmp_path):
    return save_transitions(tmp_path / "transitions", [_steps()])


def test_flat_rows_are_run_env_time_ordered_with_indices():
    a, b = _steps(R=2, E=3, T=4), _steps(R=2, E=3, T=6)[..., 4:]     # two epochs' pieces, t = 0..3 and 4..5
    flat = flatten_steps([a, b])
    assert flat.batch_size == (2 * 3 * 6,)
    row = 1 * 18 + 2 * 6 + 5                                         # run 1, env 2, t 5
    assert flat["run"][row].tolist() == [1] and flat["env"][row].tolist() == [2] and flat["t"][row].tolist() == [5]
    assert flat["observation"][row].tolist() == [1205.0, -5.0]
    assert flat["run"][:, 0].tolist() == [0] * 18 + [1] * 18
    assert flat["env"][:6, 0].tolist() == [0] * 6 and flat["t"][:6, 0].tolist() == list(range(6))


def test_a_saved_folder_loads_the_steps_and_lists_every_file(saved):
    assert saved.name == "transitions" and not stray_folder(saved).exists()
    record = json.loads((saved / CHECKSUMS).read_text())
    files = {p.relative_to(saved).as_posix() for p in saved.rglob("*") if p.is_file() and p.name != CHECKSUMS}
    assert set(record["files"]) == files and record["files"]["storage/action.memmap"]["bytes"] == 320
    assert record == buffer_checksums(saved)
    assert check_buffer_folder(saved) == {"len": R * E * T, "capacity": R * E * T, "checksum": True}
    rows = load_transitions(saved)[:]
    want = 100.0 * torch.arange(E).repeat_interleave(T) + torch.arange(T).repeat(E)   # obs_0 = 100 e + t
    assert torch.equal(rows["observation"][:, 0], want)
    assert torch.equal(rows["action"], 10 * rows["observation"][:, :1])
    assert torch.equal(rows["env"][:, 0], torch.arange(E).repeat_interleave(T))


def test_writing_again_replaces_the_folder(saved):
    (saved / "storage" / "stale.memmap").write_bytes(b"x")
    write_transitions(saved, _steps(E=2).reshape(-1))
    assert not (saved / "storage" / "stale.memmap").exists() and len(load_transitions(saved)) == 2 * T


@pytest.mark.parametrize("name, size", [("action", 320), ("observation", 640)])
def test_truncated_memmap_is_refused_and_left_as_is(saved, name, size):
    f = saved / "storage" / f"{name}.memmap"
    assert f.stat().st_size == size
    f.write_bytes(f.read_bytes()[:200])
    before = _snapshot(saved)
    with pytest.raises(BufferIntegrityError, match=rf"storage/{name}\.memmap: 200 bytes, expected {size} "
                                                   rf"\(key '{name}'.*restore it from a copy"):
        load_transitions(saved)
    assert f.stat().st_size == 200
    assert _snapshot(saved) == before   # nothing extended, zero-filled or rewritten


def test_same_size_corruption_is_caught_by_the_checksum(saved):
    f = saved / "storage" / "action.memmap"
    data = bytearray(f.read_bytes())
    data[100] ^= 0x01                     # one bit of one stored action
    f.write_bytes(bytes(data))
    before = _snapshot(saved)
    with pytest.raises(BufferIntegrityError, match=r"storage/action\.memmap: sha256 [0-9a-f]{16}\.\.\., expected "
                                                   r"[0-9a-f]{16}\.\.\. \(recorded in checksums\.json; same size"):
        load_transitions(saved)
    assert _snapshot(saved) == before and f.read_bytes() == bytes(data)
    assert len(load_transitions(saved, checksum=False)) == R * E * T   # sizes only: loads (the caller's choice)


def test_metadata_that_disagrees_with_the_file_is_refused(saved):
    meta = saved / "storage" / "meta.json"
    (saved / CHECKSUMS).unlink(missing_ok=True)   # no sidecar: the size check alone must catch it
    meta.write_text(meta.read_text().replace('"action":{"device":"cpu","shape":[40,1]',
                                             '"action":{"device":"cpu","shape":[40,3]'))
    with pytest.raises(ValueError, match=r"action\.memmap: 320 bytes, expected 960 \(key 'action', shape \[40, 3\]"):
        load_transitions(saved)


def test_a_foreign_folder_and_a_broken_sidecar_are_refused(tmp_path, saved):
    with pytest.raises(BufferIntegrityError, match="not a saved replay buffer.*point at the transitions/ folder"):
        check_buffer_folder(tmp_path / "nothing")
    (saved / CHECKSUMS).write_text('{"format": "other/1", "algorithm": "sha256", "files": {}}')
    with pytest.raises(BufferIntegrityError, match=r"unreadable checksum sidecar .*format 'other/1'"):
        check_buffer_folder(saved)


def test_a_plain_rb_dumps_folder_without_checksum_loads_with_a_note(tmp_path):
    from torchrl.data import LazyMemmapStorage, TensorDictReplayBuffer

    flat = flatten_steps([_steps()])
    rb = TensorDictReplayBuffer(storage=LazyMemmapStorage(64, scratch_dir=tmp_path / "scratch"))
    rb.extend(flat)
    rb.dumps(tmp_path / "mine")
    assert not (tmp_path / "mine" / CHECKSUMS).exists()
    with pytest.warns(UncheckedBufferWarning, match="content not verified by checksum"):
        rb = load_transitions(tmp_path / "mine")
    assert len(rb) == R * E * T and torch.equal(rb[:]["action"], flat["action"])   # 40 of the 64 saved rows
    f = tmp_path / "mine" / "storage" / "action.memmap"      # ... and a truncated one is still refused
    f.write_bytes(f.read_bytes()[:100])
    with pytest.raises(BufferIntegrityError, match="100 bytes, expected 512"):
        load_transitions(tmp_path / "mine")
    assert f.stat().st_size == 100


def test_bad_inputs_to_the_writers(tmp_path):
    assert save_transitions(tmp_path / "transitions", []) is None and not (tmp_path / "transitions").exists()
    with pytest.raises(ValueError, match=r"flatten_steps: expected .* batch size \[R, E, T\]"):
        save_transitions(tmp_path / "transitions", [_steps().reshape(-1)])
    with pytest.raises(ValueError, match=r"write_transitions: expected flat transitions.*reshape\(-1\)"):
        write_transitions(tmp_path / "transitions", _steps())
    assert not (tmp_path / "transitions").exists()


def test_a_write_killed_at_its_rename_leaves_a_complete_stray_folder(tmp_path, monkeypatch):
    """Killed just before the rename: the temporary folder is complete (it passes the check) and is
    never read as ``transitions/``; remove_stray deletes it."""
    folder = tmp_path / "transitions"

    def killed(seconds):
        raise KeyboardInterrupt

    monkeypatch.setenv(SLEEP_BEFORE_RENAME, "1")       # the test-only pause just before the rename ...
    monkeypatch.setattr("hcgl_torchrl.io.transitions.time.sleep", killed)   # ... where the kill lands
    with pytest.raises(KeyboardInterrupt):
        save_transitions(folder, [_steps()])
    monkeypatch.undo()
    stray = tmp_path / ".transitions.tmp"
    assert stray_folder(folder) == stray and not folder.exists()
    assert check_buffer_folder(stray)["checksum"] is True
    assert remove_stray(folder) and not remove_stray(folder)
    assert list(tmp_path.iterdir()) == []


def test_the_docs_example_prints_what_docs_train_md_says(tmp_path, monkeypatch):
    """docs/train.md, "`transitions/`: format, checks, reading": its snippet runs as written and prints
    its ``prints`` block (2 x 3 x 5 = 30 rows; the last is run 1, env 2, t 4)."""
    import contextlib
    import io
    import re

    text = (Path(__file__).resolve().parents[3] / "docs" / "train.md").read_text()
    section = text[text.index("### `transitions/`: format, checks, reading"):]
    section = section[:section.index("\n### ", 1)]
    code, printed = re.findall(r"```python\n(.*?)```", section, re.S)[0], re.findall(r"prints\n\n```\n(.*?)```",
                                                                                        section, re.S)[0]
    monkeypatch.chdir(tmp_path)
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        exec(compile(code, "docs/train.md", "exec"), {"__name__": "docs_example"})
    assert out.getvalue() == printed == "{'len': 30, 'capacity': 30, 'checksum': True}\ntorch.Size([30]) 1 2 4\n"
    assert (tmp_path / "my_run" / "transitions" / CHECKSUMS).is_file()


def test_read_transitions_gives_the_rows_of_torchrls_loader(saved, tmp_path):
    """read_transitions (torch alone) returns every leaf of load_transitions(folder)[:] with the same
    values, dtypes and key names, here checked against the hand-laid rows too; on a plain rb.dumps
    folder holding 40 of 64 rows, the 40 stored ones; a truncated file is refused the same way."""
    from torchrl.data import LazyMemmapStorage, TensorDictReplayBuffer

    cols, ref = read_transitions(saved), load_transitions(saved)[:]
    assert set(cols) == set(ref.keys(include_nested=True, leaves_only=True))
    for k, v in cols.items():
        assert v.dtype == ref[k].dtype and torch.equal(v, ref[k]), k
    flat = flatten_steps([_steps()])
    assert torch.equal(cols[("next", "observation")], flat["next", "observation"])
    assert cols["observation"][13].tolist() == [100.0 + 3, -3.0]                    # env 1, t 3
    rb = TensorDictReplayBuffer(storage=LazyMemmapStorage(64, scratch_dir=tmp_path / "scratch"))
    rb.extend(flat)
    rb.dumps(tmp_path / "mine")
    with pytest.warns(UncheckedBufferWarning):
        cols = read_transitions(tmp_path / "mine")
    assert cols["action"].shape == (40, 1) and torch.equal(cols[("next", "done")], flat["next", "done"])
    f = saved / "storage" / "action.memmap"
    f.write_bytes(f.read_bytes()[:100])
    with pytest.raises(BufferIntegrityError, match="100 bytes, expected 320"):
        read_transitions(saved)


def test_the_format_and_irl_import_nothing_of_the_trainer():
    """No module of hcgl_torchrl/io/ or irl/ imports hcgl_torchrl.runtime (or the trainer), at module
    level or inside a function (a static walk of every import statement)."""
    import ast

    TRAINER = ("hcgl_torchrl.runtime", "hcgl_torchrl.train")
    root = Path(__file__).resolve().parents[3]
    files = sorted([*(root / "hcgl_torchrl" / "io").rglob("*.py"), *(root / "irl").rglob("*.py")])
    def imported(node, in_package):
        if isinstance(node, ast.Import):
            return [a.name for a in node.names]
        if isinstance(node, ast.ImportFrom) and node.level == 0:
            return [node.module or ""]
        if isinstance(node, ast.ImportFrom) and in_package and node.level == 2:   # from ..runtime import x
            return [f"hcgl_torchrl.{node.module}"]
        return []

    found = []
    for f in files:
        in_package = f.is_relative_to(root / "hcgl_torchrl")
        found += [f"{f.relative_to(root)}: {name}" for node in ast.walk(ast.parse(f.read_text()))
                  for name in imported(node, in_package) if name.startswith(TRAINER)]
    assert len(files) > 20 and found == []
