"""train.py (the shim over hcgl_torchrl.train): every config composes and instantiates, smoke runs write their files, resume is exact,
bad input gives one-line errors."""
import csv
import json
import signal
import time

import pytest
from train_helpers import ROOT, cfg_for, train_cli

import train  # the repository root's train.py (train_helpers puts the root on sys.path)

EXPS = sorted(p.stem for p in (ROOT / "conf" / "exp").glob("*.yaml"))
HRL_EXPS = [e for e in EXPS if not e.startswith("irl_")]  # irl_* run offline IRL (tests/irl/experiments/test_config.py)
TINY = ["runs=2", "envs_per_run=2", "trainer.epochs=1", "trainer.train_episodes=2", "trainer.eval_episodes=2",
        "progress=false"]


@pytest.mark.parametrize("exp", HRL_EXPS)
def test_every_experiment_composes_and_instantiates(exp):
    cfg = cfg_for([f"+exp={exp}", "runs=2", "envs_per_run=2"])
    env, agent = train.build(cfg)
    assert list(env.batch_size) == [2, 2]
    assert agent.describe().startswith("Evaluation order")


@pytest.mark.parametrize("exp", HRL_EXPS)
def test_smoke_run_writes_outputs(exp, tmp_path):
    cfg = cfg_for([f"+exp={exp}", *TINY])
    s = train.run(cfg, tmp_path)
    for f in ("metrics.csv", "summary.json", "J.png", "L.png", "graph.mmd", "graph.dot", "checkpoints/last.pt",
              "transitions/storage", "config.yaml"):
        assert (tmp_path / f).exists(), f
    rows = list(csv.DictReader(open(tmp_path / "metrics.csv")))
    assert {"run", "epoch", "J", "L"} <= set(rows[0])
    assert sorted({(r["run"], r["epoch"]) for r in rows}) == [("0", "0"), ("0", "1"), ("1", "0"), ("1", "1")]
    summ = json.loads((tmp_path / "summary.json").read_text())
    assert {"name", "runs", "gamma", "epochs", "final", "wall_s", "cpu_s", "env_steps", "env_steps_per_s"} <= set(summ)
    assert summ["cpu_s"] > 0
    assert set(summ["final"]) == {"J_mean", "J_std", "L_mean", "L_std"} and summ == s
    # the saved transitions load back as a replay buffer
    from hcgl_torchrl.io.transitions import load_transitions
    rb = load_transitions(tmp_path / "transitions")
    data = rb[:]
    assert len(rb) > 0 and {"observation", "run", "env", "t"} <= set(data.keys())
    assert int(data["run"].max()) == 1  # both runs are in it


@pytest.mark.parametrize("override,key", [
    ("trainer.train_episodes=-5", "trainer.train_episodes"), ("runs=0", "runs"),
    ("trainer.eval_episodes=0", "trainer.eval_episodes"), ("dtype=float16", "dtype"),
    ("trainer.synchronous=maybe", "trainer.synchronous"), ("trainer.idle_after_quota=maybe", "trainer.idle_after_quota"),
    ("name=''", "name"), ("gamma=1.5", "gamma"),
    ("gamma=0", "gamma"), ("observation_key=[]", "observation_key"), ("observation_key=[[a,b]]", "observation_key"),
])
def test_impossible_values(override, key, tmp_path):
    with pytest.raises(ValueError, match=rf"config key `{key}` = .* is not allowed: expected"):
        train.run(cfg_for(["+exp=smoke", override]), tmp_path)
    assert not any(tmp_path.iterdir())  # nothing written


def test_resume_without_checkpoint(tmp_path):
    from hcgl_torchrl.runtime.outputs import CheckpointError
    with pytest.raises(CheckpointError, match=r"resume=.*: no .*config.yaml"):
        train.run(cfg_for(["+exp=smoke", f"resume={tmp_path}"]), tmp_path / "new")


@pytest.mark.parametrize("args,needle", [
    (["+exp=no_such_exp"], "Could not find 'exp/no_such_exp'"),
    (["+exp=smoke", "agent=no_such_agent"], "Could not find 'agent/no_such_agent'"),
    (["+exp=ship_steering_small_flat", "learner=gpomdpp"], "Could not find 'learner/gpomdpp'"),
])
def test_unknown_names_are_reported(args, needle, tmp_path):
    out = train_cli(args, tmp_path).communicate(timeout=120)[0]
    assert needle in out and "Available options" in out


@pytest.mark.slow
def test_killed_run_resumes_to_the_same_result(tmp_path):
    args = ["+exp=smoke", "trainer.epochs=6", "trainer.train_episodes=3", "trainer.eval_episodes=3", "progress=false"]
    full = tmp_path / "full"
    p = train_cli([*args, f"hydra.run.dir={full}"], tmp_path)
    p.communicate(timeout=300)
    part = tmp_path / "part"
    p = train_cli([*args, f"hydra.run.dir={part}"], tmp_path)
    ck = part / "checkpoints" / "epoch_0002.pt"
    t0 = time.time()
    while not ck.exists() and p.poll() is None and time.time() - t0 < 300:
        time.sleep(0.05)
    p.send_signal(signal.SIGKILL)
    p.communicate()
    from hcgl_torchrl.runtime.outputs import RunDir
    killed = RunDir.load_checkpoint(part)
    assert killed["epoch"] < 6, "run ended before the kill"
    p = train_cli([f"resume={part}", f"hydra.run.dir={tmp_path / 'resume_log'}"], tmp_path)
    out = p.communicate(timeout=300)[0]
    assert p.returncode == 0, out
    assert (full / "metrics.csv").read_text() == (part / "metrics.csv").read_text()
    # wall and CPU seconds add up over the killed and the resumed segment
    summ = json.loads((part / "summary.json").read_text())
    assert summ["wall_s"] > killed["wall_s"] > 0 and summ["cpu_s"] > killed["cpu_s"] > 0


@pytest.mark.slow
@pytest.mark.parametrize("launcher", [[], ["hydra/launcher=joblib", "hydra.launcher.n_jobs=2"]])
def test_multirun_sequential_and_joblib(launcher, tmp_path):
    """-m over two seeds: one run directory each; the same seed gives the same result in any launcher."""
    p = train_cli(["-m", "+exp=smoke", "seed=0,1", "progress=false", *launcher, f"hydra.sweep.dir={tmp_path}"], tmp_path)
    out = p.communicate(timeout=300)[0]
    assert p.returncode == 0, out
    finals = [json.loads((tmp_path / str(i) / "summary.json").read_text())["final"]["J_mean"] for i in (0, 1)]
    ref = train.run(cfg_for(["+exp=smoke", "seed=1", "progress=false"]), tmp_path / "ref")
    assert finals[1] == pytest.approx(ref["final"]["J_mean"], rel=1e-12) and finals[0] != finals[1]
