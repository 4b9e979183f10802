"""Issue 24, item 4: resume trusts nothing in a checkpoint.

A checkpoint is data (the run's config and its hash, env and agent state, history) that resume loads
into an env and agent rebuilt from the run's ``config.yaml``.  Corrupted files (same size or
truncated) are caught by their checksum and the error names the newest intact earlier epoch and
the ``resume_epoch=`` that continues from it; a foreign torch file, a file of pickled objects (the
old format) and another experiment's checkpoint are refused with one line; overrides given with
``resume=`` that would change the run are refused.  Reading never modifies a checkpoint."""
import re
import shutil
from pathlib import Path

import pytest
import torch

from train_helpers import train_cli, cfg_for
import train  # the repository root's train.py (train_helpers puts the root on sys.path)
from hcgl_torchrl.runtime.outputs import CheckpointError

ARGS = ["+exp=smoke", "trainer.epochs=2", "trainer.train_episodes=3", "trainer.eval_episodes=3", "progress=false"]


@pytest.fixture(scope="module")
def finished(tmp_path_factory):
    """A finished 2-epoch smoke run (checkpoints of epochs 0, 1, 2) and its metrics."""
    d = tmp_path_factory.mktemp("finished")
    train.run(cfg_for(ARGS), d)
    return d, (d / "metrics.csv").read_text()


def _copy(src: Path, dst: Path) -> Path:
    shutil.copytree(src, dst)
    return dst


def _flip(path: Path, at: float = 0.6) -> None:
    data = bytearray(path.read_bytes())
    i = int(len(data) * at)
    data[i] ^= 0xFF
    path.write_bytes(bytes(data))


@pytest.mark.parametrize("damage", ["flip", "truncate"])
def test_corrupted_checkpoint_names_the_intact_epoch_and_resume_epoch_continues_exactly(finished, tmp_path, damage):
    src, metrics = finished
    d = _copy(src, tmp_path / "run")
    for name in ("last.pt", "epoch_0002.pt"):
        p = d / "checkpoints" / name
        if damage == "flip":
            _flip(p)
        else:
            p.write_bytes(p.read_bytes()[: p.stat().st_size // 2])
    before = {p.name: p.read_bytes() for p in (d / "checkpoints").iterdir()}
    with pytest.raises(CheckpointError, match=r"last.pt is corrupted .*newest intact checkpoint is .*epoch_0001.pt: "
                                              r"continue from it with resume=.* resume_epoch=1"):
        train.run(cfg_for([f"resume={d}"]), d)
    assert {p.name: p.read_bytes() for p in (d / "checkpoints").iterdir()} == before   # reading changed nothing
    (d / "metrics.csv").write_text("stale\n")
    train.run(cfg_for([f"resume={d}", "resume_epoch=1"]), d)   # re-runs epoch 2 from epoch 1's checkpoint
    assert (d / "metrics.csv").read_text() == metrics


def test_foreign_torch_files_are_refused(finished, tmp_path):
    import argparse

    d = _copy(finished[0], tmp_path / "run")
    last = d / "checkpoints" / "last.pt"
    torch.save({"weight": torch.zeros(3), "env": 1}, last)
    with pytest.raises(CheckpointError, match=r"last.pt is not an hcgl_torchrl checkpoint \(it holds a dict with keys "
                                              r"\['env', 'weight'\]\)"):
        train.run(cfg_for([f"resume={d}"]), d)
    torch.save({"env": argparse.Namespace(a=1), "epoch": 1}, last)    # pickled objects, as the old format held
    with pytest.raises(CheckpointError, match=r"last.pt holds pickled Python objects .*this version reads only its "
                                              r"own format"):
        train.run(cfg_for([f"resume={d}"]), d)


def test_checkpoint_of_another_experiment_is_refused(finished, tmp_path):
    d = _copy(finished[0], tmp_path / "run")
    other = tmp_path / "other"
    train.run(cfg_for([*ARGS, "seed=7", "trainer.epochs=0", "trainer.save_transitions=false"]), other)
    shutil.copy(other / "checkpoints" / "last.pt", d / "checkpoints" / "last.pt")
    metrics = (d / "metrics.csv").read_bytes()
    with pytest.raises(CheckpointError, match=r"last.pt was written by another experiment than the run's config.yaml "
                                              r"\(seed: 7 vs 0; trainer.epochs: 0 vs 2; trainer.save_transitions: "
                                              r"False vs True; checkpoint vs run\)"):
        train.run(cfg_for([f"resume={d}"]), d)
    assert (d / "metrics.csv").read_bytes() == metrics


def test_overrides_with_resume_are_refused_unless_they_only_say_how_to_run(finished, tmp_path):
    d = _copy(finished[0], tmp_path / "run")
    for bad, shown in ((["trainer.eval_episodes=7"], r" \(trainer.eval_episodes is 3 in the run\)"),
                       (["+exp=ship_steering_small"], r"; it composes another config \(agent._target_: "),
                       (["seed=1"], r" \(seed is 0 in the run\)")):
        over = [f"resume={d}", *bad]
        with pytest.raises(ValueError, match=rf"the override `{re.escape(bad[0])}` would change it{shown}"):
            train.run(cfg_for(over), d, overrides=over)
    over = [f"resume={d}", "seed=0", "threads=1", "progress=false", "hydra.run.dir=x"]   # same value; how to run
    assert train.run(cfg_for(over), d, overrides=over)["epochs"] == 2


def test_cli_refuses_an_override_with_resume(finished, tmp_path):
    d = _copy(finished[0], tmp_path / "run")
    p = train_cli([f"resume={d}", "trainer.eval_episodes=7", f"hydra.run.dir={tmp_path / 'log'}"], tmp_path)
    out = p.communicate(timeout=300)[0]
    assert p.returncode != 0 and "the override `trainer.eval_episodes=7` would change it" in out, out


TINY = ["runs=2", "envs_per_run=3", "trainer.epochs=1", "trainer.train_episodes=6", "trainer.eval_episodes=3",
        "progress=false", "threads=1"]


@pytest.mark.slow
@pytest.mark.parametrize("exp", [
    ["+exp=ship_steering_small"],
    ["+exp=prey_predator", "high.initial_size=20", "high.batch_size=10", "trainer.steps_per_batch=11"],
    ["+exp=ship_steering_big_ghavamzadeh", "trainer.steps_per_batch=50", "trainer.eval_episodes=1"],
])
def test_resume_from_an_earlier_epoch_reruns_it_exactly(tmp_path, exp):
    """Learners with episode buffers, replay buffers, optimisers and eligibility traces: epoch 1 re-run
    from epoch 0's checkpoint (env and agent rebuilt from config.yaml) gives the same metrics and
    final state as the uninterrupted run."""
    d = tmp_path / "run"
    train.run(cfg_for([*exp, *TINY]), d)
    metrics = (d / "metrics.csv").read_text()
    final = train.restore(d)
    (d / "metrics.csv").write_text("stale\n")
    train.run(cfg_for([f"resume={d}", "resume_epoch=0"]), d)
    assert (d / "metrics.csv").read_text() == metrics
    again = train.restore(d)
    from hcgl_torchrl.runtime.state import state_of
    from hcgl_torchrl.value.replay import RunReplayBuffer

    a, b = state_of({"env": final["env"], "agent": final["agent"]}), state_of({"env": again["env"],
                                                                               "agent": again["agent"]})
    la, lb = _leaves(a), _leaves(b)
    assert la.keys() == lb.keys()
    for blk in final["agent"].blocks:     # replay storage: the rows written (the rest is torch.empty's)
        bufs = [getattr(getattr(x["agent"].blocks[blk], "learner", None), "buffer", None) for x in (final, again)]
        if isinstance(bufs[0], RunReplayBuffer):
            assert torch.equal(bufs[0].counts, bufs[1].counts) and int(bufs[0].counts.min()) > 0
            for r, n in enumerate(bufs[0].counts.tolist()):
                rows = slice(r * bufs[0].capacity, r * bufs[0].capacity + n)
                assert (bufs[0]._storage._storage[rows] == bufs[1]._storage._storage[rows]).all()
    for k, va in la.items():
        if "/_storage/__td__/" in k:
            continue
        vb = lb[k]
        if isinstance(va, torch.Tensor):
            assert isinstance(vb, torch.Tensor) and va.dtype == vb.dtype and va.shape == vb.shape, k
            assert torch.equal(va.isnan(), vb.isnan()) and torch.equal(va.nan_to_num(0), vb.nan_to_num(0)) \
                if va.is_floating_point() else torch.equal(va, vb), k
        else:
            assert va == vb, k


def _leaves(tree, path=""):
    """``{path: leaf}`` of a state tree."""
    if isinstance(tree, torch.Tensor):
        return {path: tree}
    out = {}
    if isinstance(tree, dict):
        for k, v in tree.items():
            out.update(_leaves(v, f"{path}/{k}"))
    elif isinstance(tree, (list, tuple)):
        for i, v in enumerate(tree):
            out.update(_leaves(v, f"{path}/{i}"))
    else:
        out[path] = tree
    return out
