"""hcgl_torchrl.runtime.shards: shard k of K runs R/K runs seeded seed + k * 1_000_000; shards that
do not split the runs are refused, before any folder exists, naming the key."""
import sys
from pathlib import Path

import pytest
from omegaconf import OmegaConf

from hcgl_torchrl.config import ConfigError
from hcgl_torchrl.config.cli import precheck
from hcgl_torchrl.config.validation import validate
from hcgl_torchrl.runtime.shards import SEED_STRIDE, job_config, job_seed

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))   # train_helpers
from train_helpers import CONF, cfg_for  # noqa: E402


def test_job_config_of_each_shard():
    cfg = OmegaConf.create({"seed": 5, "runs": 6, "shard": {"index": 2, "count": 3}, "name": "x"})
    job = job_config(cfg)
    assert (job.runs, job.seed, job.shard) == (2, 5 + 2_000_000, None)
    assert job_config(job) is job                       # applying it twice changes nothing
    assert cfg.runs == 6 and cfg.seed == 5              # the given config is left as it was
    plain = OmegaConf.create({"seed": 5, "runs": 6, "shard": {"index": 0, "count": 1}})
    assert job_config(plain) is plain
    assert job_seed(3, 0) == 3 and job_seed(3, 1) == 3 + SEED_STRIDE == 1_000_003


def test_a_shard_builds_its_own_runs():
    import train

    env, _ = train.build(cfg_for(["+exp=smoke", "runs=4", "shard.count=2", "shard.index=1"]))
    ref, _ = train.build(cfg_for(["+exp=smoke", "runs=2", f"seed={SEED_STRIDE}"]))
    assert list(env.batch_size) == [2, 4]
    assert (env.rng.get_state() == ref.rng.get_state()).all()   # seeded as seed + 1_000_000


@pytest.mark.parametrize("over,key,needle", [
    (["runs=3", "shard.count=2"], "shard.count", "does not divide runs = 3"),
    (["runs=4", "shard.count=2", "shard.index=2"], "shard.index", "must be below shard.count = 2"),
    (["shard.count=0"], "shard.count", "is not allowed"),
])
def test_shards_that_do_not_split_the_runs(over, key, needle, capsys):
    with pytest.raises(ConfigError, match=needle) as e:
        validate(cfg_for(["+exp=smoke", *over]))
    assert e.value.key == key
    with pytest.raises(SystemExit) as e:      # the command line's check, before Hydra makes a folder
        precheck(["-m", "+exp=smoke", *over[:-1], over[-1] + ",0" if "index" in over[-1] else over[-1]], Path(CONF))
    err = capsys.readouterr().err.strip()
    assert e.value.code == 2 and err.startswith("hcgl_torchrl: config error:") and "\n" not in err and key in err
