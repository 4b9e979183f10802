"""Issue 24, item 3: a run killed (SIGKILL) while it saves ``transitions/`` -- after its final
checkpoint, before the finished temporary folder is renamed into place -- writes ``transitions/``
when resumed, byte for byte as the uninterrupted run does, and leaves no temporary folder.

The final checkpoint keeps the last evaluation's batches, so resume writes the folder without
re-running anything.  The kill lands at the rename through the test-only hook
``HCGL_TEST_SLEEP_BEFORE_TRANSITIONS_RENAME`` (seconds to sleep just before it)."""
import json
import os
import signal
import time
from pathlib import Path

import pytest

from train_helpers import train_cli, cfg_for
import train  # the repository root's train.py (train_helpers puts the root on sys.path)
from hcgl_torchrl.io.transitions import SLEEP_BEFORE_RENAME, load_transitions
from hcgl_torchrl.runtime.outputs import RunDir

ARGS = ["+exp=smoke", "trainer.epochs=1", "progress=false"]


def _files(folder: Path) -> dict:
    return {p.relative_to(folder).as_posix(): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


@pytest.mark.slow
def test_kill_during_transitions_save_is_completed_on_resume(tmp_path):
    full = tmp_path / "full"
    train.run(cfg_for(ARGS), full)                       # the uninterrupted run

    part = tmp_path / "part"
    os.environ[SLEEP_BEFORE_RENAME] = "120"
    try:
        p = train_cli([*ARGS, f"hydra.run.dir={part}"], tmp_path)
    finally:
        del os.environ[SLEEP_BEFORE_RENAME]
    done = part / ".transitions.tmp" / "checksums.json"   # the last file written before the rename
    t0 = time.time()
    while not done.exists() and p.poll() is None and time.time() - t0 < 300:
        time.sleep(0.05)
    p.send_signal(signal.SIGKILL)
    out = p.communicate()[0]
    assert done.exists(), out
    assert not (part / "transitions").exists()
    assert RunDir.load_checkpoint(part)["epoch"] == 1

    s = train.run(cfg_for([f"resume={part}"]), part)
    assert not (part / ".transitions.tmp").exists()
    got, want = _files(part / "transitions"), _files(full / "transitions")
    assert set(got) == set(want)
    for name in want:   # the data byte for byte; the metadata as JSON (tensordict's key order may differ)
        if not name.endswith(".json"):
            assert got[name] == want[name], name
        elif name != "checksums.json":
            assert json.loads(got[name]) == json.loads(want[name]), name
    sums = [json.loads(f["checksums.json"])["files"] for f in (got, want)]
    assert {k: v for k, v in sums[0].items() if not k.endswith(".json")} == \
        {k: v for k, v in sums[1].items() if not k.endswith(".json")}
    a, b = load_transitions(part / "transitions")[:], load_transitions(full / "transitions")[:]
    assert a.batch_size == b.batch_size and a.batch_size[0] > 0
    assert (a == b).all()
    assert (part / "metrics.csv").read_text() == (full / "metrics.csv").read_text()
    assert s["final"] == train.run(cfg_for([f"resume={full}"]), full)["final"]


def test_stray_temporary_folder_is_removed_on_resume(tmp_path):
    """Resuming a finished run without transitions (save_transitions off) still clears a stray folder."""
    train.run(cfg_for([*ARGS, "trainer.epochs=0", "trainer.save_transitions=false"]), tmp_path)
    (tmp_path / ".transitions.tmp" / "storage").mkdir(parents=True)
    train.run(cfg_for([f"resume={tmp_path}"]), tmp_path)
    assert not (tmp_path / ".transitions.tmp").exists() and not (tmp_path / "transitions").exists()
