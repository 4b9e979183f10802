"""Issue 24, item 7: learner statistics are averaged over the runs that updated (``nanmean``); the
W&B logger records the resolved config as hyperparameters and a resumed run continues the same
W&B run (its id kept in ``<run dir>/wandb_id.txt``).  W&B runs offline: no network."""
import math
import time

import torch

from train_helpers import cfg_for
import train  # the repository root's train.py (train_helpers puts the root on sys.path)
from hcgl_torchrl.train import WANDB_ID, learner_scalars


def test_learner_scalars_skip_runs_without_an_update():
    stats = {"high": {"loss": torch.tensor([1.0, float("nan"), 4.0]), "n": torch.tensor([2, 3, 7])},
             "low": {"loss": torch.tensor([float("nan"), float("nan")]), "lr": 0.5}}
    got = learner_scalars(stats)
    assert set(got) == {"high/loss", "high/n", "low/loss", "low/lr"}
    assert got["high/loss"] == 2.5          # (1 + 4) / 2: the run without an update is left out
    assert got["high/n"] == 4.0             # integer statistics: (2 + 3 + 7) / 3
    assert math.isnan(got["low/loss"])      # no run updated
    assert got["low/lr"] == 0.5


def test_wandb_logs_hparams_and_resume_continues_the_run(tmp_path, monkeypatch):
    monkeypatch.setenv("WANDB_MODE", "offline")
    monkeypatch.setenv("WANDB_SILENT", "true")
    cfg = cfg_for(["+exp=smoke", "logger=wandb", "trainer.epochs=0", "trainer.save_transitions=false",
                   "trainer.steps_per_batch=77", "progress=false"])
    train.run(cfg, tmp_path)
    run_id = (tmp_path / WANDB_ID).read_text().strip()
    assert len(run_id) >= 6
    first = sorted((tmp_path / "wandb").glob("offline-run-*"))
    assert [d.name.rsplit("-", 1)[1] for d in first] == [run_id]
    record, t0 = b"", time.time()   # the run's records hold the config as JSON; W&B's service may
    while b'"steps_per_batch":77' not in record and time.time() - t0 < 30:   # still be writing them
        record = (first[0] / f"run-{run_id}.wandb").read_bytes()
        time.sleep(0.2)
    assert b'"steps_per_batch":77' in record and b'"eval_episodes":4' in record

    time.sleep(1.1)   # W&B names offline folders by the second: two segments in one second would share one
    train.run(cfg_for([f"resume={tmp_path}"]), tmp_path)
    segments = sorted((tmp_path / "wandb").glob("offline-run-*"))
    assert len(segments) == 2 and {d.name.rsplit("-", 1)[1] for d in segments} == {run_id}
    assert (tmp_path / WANDB_ID).read_text().strip() == run_id
