"""train.py on submitit's local launcher (conf/hydra/launcher/local.yaml), sharded: a 4-run smoke
experiment as 2 jobs x 2 runs writes both run directories, each equal to the plain run of its
shard's seed done in this process, and the merge joins them in the experiment's run order."""
import csv
import json

import pytest
from train_helpers import cfg_for, train_cli

import train
from hcgl_torchrl.runtime.merge import merge
from hcgl_torchrl.runtime.shards import SEED_STRIDE

SMALL = ["envs_per_run=2", "trainer.epochs=1", "trainer.train_episodes=2", "trainer.eval_episodes=2",
         "trainer.save_transitions=false", "progress=false"]


def rows(path):
    return [(r["run"], r["epoch"], r["J"], r["L"]) for r in csv.DictReader(open(path))]


@pytest.mark.slow
@pytest.mark.timeout(240)
def test_submitit_local_sharded_sweep(tmp_path):
    sweep = tmp_path / "sweep"
    p = train_cli(["-m", "+exp=smoke", "hydra/launcher=local", "runs=4", "shard.count=2", "shard.index=0,1", *SMALL,
                   f"hydra.sweep.dir={sweep}"], tmp_path)
    out = p.communicate(timeout=230)[0]
    assert p.returncode == 0, out
    for k in (0, 1):     # shard k is the 2-run experiment of seed k * 1_000_000, launcher or not
        ref = tmp_path / f"ref{k}"
        train.run(cfg_for(["+exp=smoke", "runs=2", f"seed={k * SEED_STRIDE}", *SMALL]), ref)
        assert rows(sweep / str(k) / "metrics.csv") == rows(ref / "metrics.csv")
        s = json.loads((sweep / str(k) / "summary.json").read_text())
        assert s["runs"] == 2 and s["shard"] == {"index": k, "count": 2, "seed": k * SEED_STRIDE}
        assert s["final"] == json.loads((ref / "summary.json").read_text())["final"]
    merged = merge([sweep / "1", sweep / "0"], tmp_path / "merged")
    r0, r1 = rows(sweep / "0" / "metrics.csv"), rows(sweep / "1" / "metrics.csv")
    shifted = [(str(int(r) + 2), e, j, l) for r, e, j, l in r1]
    want = sorted(r0 + shifted, key=lambda r: (int(r[1]), int(r[0])))
    assert rows(tmp_path / "merged" / "metrics.csv") == want and merged["runs"] == 4


@pytest.mark.parametrize("preset,target,want", [
    ("local", "LocalLauncher", {"cpus_per_task": 1, "gpus_per_node": 0, "timeout_min": 60, "mem_gb": 4}),
    ("slurm_cpu", "SlurmLauncher", {"partition": None, "cpus_per_task": 1, "gpus_per_node": 0, "timeout_min": 240,
                                    "mem_gb": 8, "array_parallelism": 64}),
    ("slurm_gpu", "SlurmLauncher", {"partition": None, "cpus_per_task": 4, "gpus_per_node": 1, "timeout_min": 240,
                                    "mem_gb": 32, "array_parallelism": 8}),
])
def test_launcher_presets_compose_on_the_plugin_schema(preset, target, want):
    """Each preset composes against the submitit plugin's typed config (a misspelt key fails here)
    with the values docs/cluster.md lists."""
    from hydra import compose, initialize_config_dir
    from train_helpers import CONF

    with initialize_config_dir(config_dir=CONF, version_base="1.3"):
        cfg = compose(config_name="config", overrides=["+exp=smoke", f"hydra/launcher={preset}"],
                      return_hydra_config=True)
    launcher = cfg.hydra.launcher
    assert launcher._target_.endswith(f"submitit_launcher.{target}")
    assert {k: launcher[k] for k in want} == want
