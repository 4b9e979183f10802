"""The IRL experiment configs (conf/exp/irl_*.yaml): each composes, validates and runs a tiny budget
through train.py; bad values are one-line errors naming the key, and nothing is written."""
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from irl.experiments import check_irl_config
from irl_helpers import compose, run_train

ROOT = Path(__file__).resolve().parents[3]
IRL_EXPS = sorted(p.stem for p in (ROOT / "conf" / "exp").glob("irl_*.yaml"))
TINY = {"irl_lqr": ["irl.counts=[10,20]", "irl.repetitions=2", "irl.dims=[2]"],
        "irl_nls": ["irl.counts=[20]", "irl.repetitions=2", "irl.imitator.n=[9,9]", "irl.imitator.rollouts=2"],
        "irl_ship": ["irl.counts=[10]", "irl.repetitions=1", "irl.horizon=40", "irl.expert.reinforce.iterations=2",
                     "irl.imitator.iterations=2", "irl.classifiers.iterations=5", "irl.rbf_variant.methods=[]",
                     "irl.expert.policy_rbf=[2,2,2,1]"],
        "irl_lqr_unknown_policy": ["irl.counts=[10]", "irl.repetitions=2", "irl.dims=[2]", "irl.policies=[0,1]"],
        "irl_lqr_map_vs_mle": ["irl.counts=[10]", "irl.repetitions=2", "irl.dims=[2]", "irl.policies=[diagonal,1]"]}


def test_the_irl_experiments_are_known():
    assert IRL_EXPS == ["irl_lqr", "irl_lqr_map_vs_mle", "irl_lqr_unknown_policy", "irl_nls", "irl_ship"]


@pytest.mark.parametrize("exp", IRL_EXPS)
def test_composes_validates_and_runs_tiny(exp, tmp_path):
    from omegaconf import OmegaConf

    cfg = compose([f"+exp={exp}"])
    check_irl_config(OmegaConf.to_container(cfg.irl, resolve=True))
    s = run_train([f"+exp={exp}", *TINY[exp]], tmp_path)
    saved = json.loads((tmp_path / "summary.json").read_text())
    assert saved == json.loads(json.dumps(s))
    assert {"name", "experiment", "seed", "repetitions", "counts", "methods", "wall_s", "results", "settings"} <= set(s)
    assert (tmp_path / "config.yaml").is_file() and len(list(tmp_path.glob("*.png"))) >= 2
    again = run_train([f"+exp={exp}", *TINY[exp]], tmp_path / "again")      # seeded: the same numbers
    assert _means(again) == pytest.approx(_means(s), rel=1e-9, abs=1e-12)   # (solver round-off aside)


def _means(s):
    r = s["results"]
    if s["experiment"] == "lqr":
        return [v for p in r["problems"].values() for m in p["mean_error"].values() for v in m]
    if s["experiment"] == "unknown_policy":
        return [v for p in r["problems"].values() for m in p["variants"].values() for v in m["mean_error"]
                if v is not None]
    return [v for m in r["mean_feature_error"].values() for v in m if v is not None]   # (a failed constraint: None)


@pytest.mark.parametrize("override,key", [
    ("irl.counts=[1]", "irl.counts"), ("irl.omega.dim2=[0.5,0.6]", "irl.omega.dim2"),
    ("irl.methods=[no_such_method]", "irl.methods"), ("irl.baseline=median", "irl.baseline"),
    ("irl.counts=[2,10]", "irl.counts"),          # MLE / MAP need more trajectories than the 3 parameters
])
def test_bad_values_are_named_and_nothing_is_written(override, key, tmp_path):
    with pytest.raises(ValueError, match=rf"config key `{key}`.* expected"):
        run_train(["+exp=irl_lqr", override], tmp_path)
    assert not any(tmp_path.iterdir())


def test_train_py_command_prints_the_table(tmp_path):
    env = dict(os.environ, PYTHONPATH=str(ROOT), HYDRA_FULL_ERROR="0")
    out = subprocess.run([sys.executable, str(ROOT / "train.py"), "+exp=irl_lqr", *TINY["irl_lqr"],
                          "irl.methods=[some_irl,girl]", f"hydra.run.dir={tmp_path}"], cwd=tmp_path, env=env,
                         capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stdout + out.stderr
    assert "2d ||omega - omega*||" in out.stdout and "some_irl" in out.stdout
    assert (tmp_path / "summary.json").is_file()
