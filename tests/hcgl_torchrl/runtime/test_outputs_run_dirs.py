"""Issue 24, item 2: a run directory is never shared.  Two runs launched at the same moment write
two folders (``hydra.run.dir`` holds the timestamp, the seed and the process id), and a fresh run
into a folder that already holds a run is refused before anything is written."""
from pathlib import Path

import pytest
from omegaconf import OmegaConf

from train_helpers import train_cli, cfg_for
import train  # the repository root's train.py (train_helpers puts the root on sys.path)

FAST = ["+exp=smoke", "trainer.epochs=0", "trainer.save_transitions=false", "progress=false"]


def _snapshot(folder: Path) -> dict:
    return {p.relative_to(folder).as_posix(): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


@pytest.mark.slow
def test_two_runs_started_together_get_two_folders(tmp_path):
    procs = [train_cli([*FAST, f"seed={s}"], tmp_path) for s in (0, 1)]   # both started before either runs
    outs = [p.communicate(timeout=300)[0] for p in procs]
    assert [p.returncode for p in procs] == [0, 0], outs
    dirs = sorted((tmp_path / "outputs" / "smoke").iterdir())
    assert len(dirs) == 2, dirs
    seeds = sorted(OmegaConf.load(d / "config.yaml").seed for d in dirs)
    assert seeds == [0, 1]
    for d in dirs:   # each folder's name carries its own seed, and its metrics are its own
        assert f"_seed{OmegaConf.load(d / 'config.yaml').seed}_" in d.name
        assert (d / "metrics.csv").is_file() and (d / "checkpoints" / "last.pt").is_file()
    assert (dirs[0] / "metrics.csv").read_text() != (dirs[1] / "metrics.csv").read_text()


def test_fresh_run_into_a_used_folder_is_refused(tmp_path):
    train.run(cfg_for([*FAST, "seed=0"]), tmp_path)
    before = _snapshot(tmp_path)
    assert {"config.yaml", "metrics.csv", "checkpoints/last.pt"} <= set(before)
    with pytest.raises(ValueError, match=rf"run directory {tmp_path} already holds a run \(config.yaml, checkpoints, "
                                         rf"metrics.csv\); continue it with resume={tmp_path}, or .*hydra.run.dir="):
        train.run(cfg_for([*FAST, "seed=1"]), tmp_path)
    assert _snapshot(tmp_path) == before   # the old run's files are untouched


def test_refusal_from_the_command_line(tmp_path):
    """The command line gives the same error; only Hydra's own .hydra/ and train.log are rewritten."""
    run_dir = tmp_path / "run"
    train.run(cfg_for([*FAST, "seed=0"]), run_dir)
    before = _snapshot(run_dir)
    p = train_cli([*FAST, "seed=1", f"hydra.run.dir={run_dir}"], tmp_path)
    out = p.communicate(timeout=300)[0]
    assert p.returncode == 2 and out.count("\n") == 1, out   # one line, no traceback
    assert f"hcgl_torchrl: config error: run directory {run_dir} already holds a run" in out and f"resume={run_dir}" in out
    after = _snapshot(run_dir)
    assert {k: v for k, v in after.items() if not k.startswith(".hydra/") and k != "train.log"} == \
        {k: v for k, v in before.items() if not k.startswith(".hydra/")}
