"""Config faults (issue: "unknown and impossible config values pass"): a misspelt or unknown key fails
by name, a value out of range or of the wrong type with what is allowed, as one line on stderr with
exit status 2 and before any run folder exists; the settings dataclasses are the one source of each
component's defaults; ``validate`` works on a loaded run config too."""
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

from hcgl_torchrl.config import ConfigError, validate

ROOT = Path(__file__).resolve().parents[3]
PREFIX = "hcgl_torchrl: config error: "


def _cfg(overrides):
    with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base="1.3"):
        return compose(config_name="config", overrides=overrides)


@pytest.mark.parametrize("exp,override,key,needle", [
    ("ship_steering_small", "+agent.high.fit_evry=5", "agent.high.fit_evry", "is unknown: did you mean `fit_every`?"),
    ("smoke", "+agent.foo=1", "agent", "does not accept 'foo'"),
    ("smoke", "+trainer.epoch=3", "trainer.epoch", "is unknown: did you mean `epochs`?"),
    ("smoke", "+seeds=3", "seeds", "is unknown: did you mean `seed`?"),
    ("smoke", "+env.preset_=big", "env.preset_", "is unknown: did you mean `preset`?"),
    ("ship_steering_small_flat", "learner.sigma=-1", "learner.sigma", "= -1.0 is not allowed: expected a number > 0"),
    ("smoke", "trainer.save_transitions=maybe", "trainer.save_transitions", "expected true or false"),
    ("smoke", "seed=-1", "seed", "= -1 is not allowed: expected an int >= 0"),
    ("smoke", "runs=0", "runs", "= 0 is not allowed: expected an int >= 1"),
    ("ship_steering_small", "agent.low.horizon=0", "agent.low.horizon", "expected an int >= 1"),
    ("ship_steering_small", "agent.high.reward=foo", "agent.high.reward",
     "expected one of discounted, episode_discounted"),
    ("smoke", "dtype=float16", "dtype", "expected one of null, float32, float64"),
    ("prey_predator", "high.lr=-1", "high.lr", "expected a number > 0"),
    ("prey_predator", "agent.low.fourier_bounds=swapped", "agent.low.fourier_bounds", "one of thesis, orig"),
    ("segway", "+env.wrap_alpah=true", "env.wrap_alpah", "did you mean `wrap_alpha`?"),
    ("smoke", "+env.dt=fast", "env.dt", "expected a number"),
    ("ship_steering_big_ghavamzadeh", "agent.low.n_tiles=[5,5]", "agent.low.n_tiles", "of length 3"),
])
def test_bad_key_or_value_is_named(exp, override, key, needle):
    with pytest.raises(ConfigError) as e:
        validate(_cfg([f"+exp={exp}", override]))
    assert e.value.key == key and needle in str(e.value) and "\n" not in str(e.value)
    assert isinstance(e.value, ValueError)


@pytest.mark.parametrize("overrides", [
    ["+exp=smoke", "+env.check_finite=false"], ["+exp=smoke", "observation_key=[observation]"],
    ["+exp=prey_predator", "high=ddqn"], ["+exp=segway", "pair=reps_rwr"], ["+exp=segway_flat", "learner=reps"],
    *[[f"+exp={p.stem}"] for p in sorted((ROOT / "conf" / "exp").glob("*.yaml"))],
])
def test_every_experiment_validates(overrides):
    validate(_cfg(overrides))


def test_one_source_of_defaults():
    """The experiment's default is the dataclass's, for YAML and Python callers alike; the library's
    DQNConfig keeps its generic one."""
    from hcgl_torchrl.experiments.prey_predator import PreyHigh, hcgl_agent
    from hcgl_torchrl.value import DQNConfig

    assert _cfg(["+exp=prey_predator"]).high.decisions_per_update == 10 == PreyHigh().decisions_per_update
    assert hcgl_agent(1, high={"initial_size": 8}).blocks["C_H"].learner.cfg.decisions_per_update == 10
    assert DQNConfig().decisions_per_update == 1
    for name in ("dqn", "ddqn"):     # the YAML holds what differs only
        assert "initial_size" not in OmegaConf.load(ROOT / "conf" / "high" / f"{name}.yaml")


def test_python_dicts_are_checked_by_name():
    from hcgl_torchrl.experiments.ship_steering import ShipHigh, hcgl_agent

    with pytest.raises(ConfigError, match=r"`agent\.high\.fit_evry` is unknown: did you mean `fit_every`"):
        hcgl_agent(high={"fit_evry": 5})
    with pytest.raises(ConfigError, match=r"`agent\.low\.sigma` = -0\.1 is not allowed: expected a number > 0"):
        hcgl_agent(low={"sigma": -0.1})
    g = hcgl_agent(2, high=ShipHigh(fit_every=7))
    assert g.blocks["C_H"].learner.n_episodes == 7 and g.blocks["C_L"].learner.n_episodes == 10


def test_validate_a_loaded_run_config(tmp_path):
    """What resume reads: the run directory's resolved config.yaml."""
    f = tmp_path / "config.yaml"
    f.write_text(OmegaConf.to_yaml(_cfg(["+exp=ship_steering_small"]), resolve=True))
    validate(OmegaConf.load(f))
    bad = OmegaConf.load(f)
    bad.agent.low.fit_every = 0
    with pytest.raises(ConfigError, match=r"`agent\.low\.fit_every` = 0 is not allowed"):
        validate(bad)


# a user's factory typed with a dataclass gets the same checks
USER = '''
from dataclasses import dataclass
from hcgl_torchrl.config import setting


@dataclass
class Gain:
    c: float = setting(1.0, ge=0, help="the offset")


def make_agent(runs, seed, gain: Gain | dict | None = None):
    raise AssertionError("not built by validate")
'''


def test_user_factory_annotated_with_a_dataclass(tmp_path, monkeypatch):
    (tmp_path / "usermod.py").write_text(textwrap.dedent(USER))
    monkeypatch.syspath_prepend(str(tmp_path))
    base = ["+exp=smoke", "~agent", "+agent._target_=usermod.make_agent"]
    validate(_cfg([*base, "+agent.gain.c=2.0"]))
    with pytest.raises(ConfigError, match=r"`agent\.gain\.c` = -1\.0 is not allowed: expected a number >= 0 "
                                          r"\(the offset\)"):
        validate(_cfg([*base, "+agent.gain.c=-1.0"]))
    with pytest.raises(ConfigError, match=r"`agent\.gain\.cc` is unknown: did you mean `c`"):
        validate(_cfg([*base, "+agent.gain.cc=1"]))


# ------------------------------------------------------------------------ the real command line
def _cli(args, cwd, full_error="0", module=False):
    env = dict(os.environ, PYTHONPATH=str(ROOT), HYDRA_FULL_ERROR=full_error)
    cmd = [sys.executable, "-m", "hcgl_torchrl.train"] if module else [sys.executable, str(ROOT / "train.py")]
    return subprocess.run([*cmd, *args], cwd=cwd, env=env, capture_output=True, text=True, timeout=120)


def _one_line_error(p, *needles):
    lines = p.stderr.strip().splitlines()
    assert p.returncode == 2 and len(lines) == 1 and lines[0].startswith(PREFIX), p.stderr
    assert all(n in lines[0] for n in needles), lines[0]
    return lines[0]


def test_cli_unknown_key_one_line_and_no_folder(tmp_path):
    """Hydra's own composition error (a key the typed node has not) as one line, nothing created."""
    p = _cli(["+exp=ship_steering_small", "agent.high.fit_evry=5"], tmp_path)
    _one_line_error(p, "agent.high.fit_evry", "not in 'ShipHigh'")
    assert not any(tmp_path.iterdir())       # no outputs/ folder


def test_cli_bad_value_in_a_sweep_job_before_any_folder(tmp_path):
    p = _cli(["-m", "+exp=smoke", "seed=0,-1", f"hydra.sweep.dir={tmp_path / 'sweep'}"], tmp_path)
    _one_line_error(p, "config key `seed` = -1 is not allowed: expected an int >= 0", "(job +exp=smoke seed=-1 ")
    assert not any(tmp_path.iterdir())       # job 0 was not started either


def test_cli_user_folder_yaml_typo(tmp_path):
    """``python -m hcgl_torchrl.train --config-dir conf``: a typo inside the user's YAML file."""
    (tmp_path / "conf" / "exp").mkdir(parents=True)
    (tmp_path / "conf" / "exp" / "typo.yaml").write_text(
        "# @package _global_\nname: typo\ntrainer:\n  epoch: 3\n")
    p = _cli(["--config-dir", "conf", "+exp=typo", f"hydra.run.dir={tmp_path / 'run'}"], tmp_path, module=True)
    _one_line_error(p, "`trainer.epoch` is unknown: did you mean `epochs`?")
    assert sorted(x.name for x in tmp_path.iterdir()) == ["conf"]


def test_cli_full_error_gives_the_traceback(tmp_path):
    p = _cli(["+exp=smoke", "runs=0", f"hydra.run.dir={tmp_path / 'run'}"], tmp_path, full_error="1")
    assert p.returncode != 0 and "Traceback" in p.stderr and "ConfigError" in p.stderr
    assert not (tmp_path / "run").exists()
