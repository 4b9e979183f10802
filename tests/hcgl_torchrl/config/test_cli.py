"""hcgl_torchrl.config.cli: the jobs of a sweep as the pre-folder check sees them, Optuna's
interval sweeps included (checked at their two ends, docs/cluster.md)."""
from pathlib import Path

import pytest

import hcgl_torchrl.config.store  # noqa: F401  (the settings dataclasses the conf/ groups pull in)
from hcgl_torchrl.config.cli import job_overrides, precheck

CONF = Path(__file__).resolve().parents[3] / "conf"


def test_sweeps_expand_as_the_basic_sweeper_and_intervals_at_their_ends():
    assert job_overrides(["a=1,2", "b=x"], True) == [["a=1", "b=x"], ["a=2", "b=x"]]
    assert job_overrides(["e=tag(log, interval(1, 100))", "n=int(interval(2, 5))"], True) == [
        ["e=1.0", "n=2"], ["e=1.0", "n=5"], ["e=100.0", "n=2"], ["e=100.0", "n=5"]]
    assert job_overrides(["a=1,2"], False) == [["a=1,2"]]


def test_an_interval_reaching_outside_the_allowed_values_is_a_config_error(capsys):
    precheck(["-m", "+exp=smoke", "hydra/sweeper=optuna_max_j", "envs_per_run=int(interval(1, 8))"], CONF)
    with pytest.raises(SystemExit) as e:
        precheck(["-m", "+exp=smoke", "hydra/sweeper=optuna_max_j", "envs_per_run=int(interval(0, 8))"], CONF)
    err = capsys.readouterr().err.strip()
    assert e.value.code == 2 and "\n" not in err and "config key `envs_per_run` = 0 is not allowed" in err
