"""hcgl_torchrl.train from a user's own folder, the one docs/train.md ("Your own experiment") shows:
their module (a TorchRL env and an agent factory) and their conf/exp/<name>.yaml outside the
repository, run as ``python -m hcgl_torchrl.train
--config-dir ./conf +exp=<name>`` with that folder as the working directory, one run and a ``-m``
sweep; the console-script path (no cwd on sys.path) through ``cli()``; the env contract's errors."""
import csv
import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]

DOC = (ROOT / "docs" / "train.md").read_text().split("## Your own experiment", 1)[1]
# The user's folder is the one docs/train.md shows: its module (x_{t+1} = x_t + a, reward x_{t+1}, the
# episode terminates after `horizon` steps; observation key `pos`, no `gamma` attribute, so the
# config sets both) and its conf/exp/walk.yaml (the default env and agent dropped, its own inline).
MODULE = DOC.split("```python\n", 1)[1].split("```", 1)[0]
EXP = DOC.split("```yaml\n", 1)[1].split("```", 1)[0]
# The same as group files of the user's conf/ (conf/env/walk.yaml, conf/agent/walk.yaml), picked by name.
GROUPS = {
    "env/walk.yaml": "_target_: mymodule.make_env\nhorizon: 4\n",
    "agent/walk.yaml": "_target_: mymodule.make_agent\nc: 1.0\n",
    "exp/walk_groups.yaml": "# @package _global_\ndefaults:\n  - override /env: walk\n  - override /agent: walk\n"
                            + "name:" + EXP.split("\nname:", 1)[1],   # the same keys from `name:` on
}


def _folder(tmp_path):
    (tmp_path / "mymodule.py").write_text(textwrap.dedent(MODULE))
    for d in ("exp", "env", "agent"):
        (tmp_path / "conf" / d).mkdir(parents=True)
    (tmp_path / "conf" / "exp" / "walk.yaml").write_text(EXP.lstrip())
    for f, text in GROUPS.items():
        (tmp_path / "conf" / f).write_text(text.lstrip())
    return tmp_path


def _run(args, cwd, exp="walk", python_args=("-m", "hcgl_torchrl.train"), flags=()):
    # PYTHONPATH: this checkout's package (the venv's editable install may point at another one)
    env = dict(os.environ, PYTHONPATH=str(ROOT), HYDRA_FULL_ERROR="0")
    args = [*flags, f"+exp={exp}", "progress=false", *args]
    p = subprocess.run([sys.executable, *python_args, "--config-dir", "conf", *args], cwd=cwd, env=env,
                       stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, timeout=120)
    assert p.returncode == 0, p.stdout
    return p.stdout


# x_0 = 0 and u = x + 1 give x_t = 2^t - 1, rewards 1, 3, 7, 15 over the 4 steps; with gamma 0.5
# J = 1 + 0.5 * 3 + 0.25 * 7 + 0.125 * 15 = 6.125 for every episode, L = 4.
J_WALK, L_WALK = 6.125, 4.0


def test_user_folder_run(tmp_path):
    cwd = _folder(tmp_path)
    out = _run(["hydra.run.dir=outputs/walk/run"], cwd)
    assert "walk: final J 6.12 +- 0.00, L 4.0" in out
    run = cwd / "outputs" / "walk" / "run"
    rows = list(csv.DictReader(open(run / "metrics.csv")))
    assert sorted((r["run"], r["epoch"]) for r in rows) == [("0", "0"), ("0", "1"), ("1", "0"), ("1", "1")]
    assert all(float(r["J"]) == pytest.approx(J_WALK, abs=1e-6) and float(r["L"]) == L_WALK for r in rows)
    s = json.loads((run / "summary.json").read_text())
    assert s["name"] == "walk" and s["gamma"] == 0.5 and s["runs"] == 2
    # 3 phases (epoch 0 evaluates, epoch 1 trains and evaluates), each one batch of 8 steps on the
    # 2 x 3 envs (3 episodes per run = one 4-step episode per env, all within the first batch)
    assert s["env_steps"] == 3 * 8 * 2 * 3


def test_user_folder_sweep_writes_each_run(tmp_path):
    cwd = _folder(tmp_path)
    out = _run(["seed=0,1", "agent.c=1.0,0.0", "trainer.epochs=0", "hydra.sweep.dir=multirun/walk"], cwd,
               exp="walk_groups", flags=["-m"])
    assert out.count("walk: final J") == 4
    sweep = cwd / "multirun" / "walk"
    finals = {}
    for i in range(4):
        s = json.loads((sweep / str(i) / "summary.json").read_text())
        cfg = (sweep / str(i) / "config.yaml").read_text()
        finals[("seed: 1" in cfg, "c: 0.0" in cfg)] = s["final"]["J_mean"]
    # c = 0: u = x keeps x = 0, J = 0; the env is deterministic, so the seed changes nothing
    assert finals == {(False, False): pytest.approx(J_WALK), (True, False): pytest.approx(J_WALK),
                      (False, True): 0.0, (True, True): 0.0}


def test_console_script_puts_cwd_on_path(tmp_path):
    """``hcgl-train`` runs ``cli()`` from a script outside the folder: ``-P`` keeps the cwd off
    ``sys.path`` as a console script does, so only ``cli()`` makes ``mymodule`` importable."""
    cwd = _folder(tmp_path)
    code = "import sys; from hcgl_torchrl.train import cli; sys.argv[0] = 'hcgl-train'; cli()"
    out = _run(["trainer.epochs=0", "hydra.run.dir=outputs/cli"], cwd, python_args=("-P", "-c", code, ))
    assert "walk: final J 6.12" in out


# ---------------------------------------------------------------- the env contract, in-process
# Factories that break it (and two of other batch shapes), appended to the user's module.
BROKEN = '''

def no_seed(batch_size, horizon=4):
    return Walk(batch_size)


def not_torchrl(batch_size, seed, horizon=4):
    import gymnasium
    return gymnasium.make("Pendulum-v1")


def wrong_batch(batch_size, seed, horizon=4):
    return Walk([5])


def raises(batch_size, seed, **kwargs):
    raise TypeError("boom")


class WalkGamma(Walk):
    gamma = 0.9


def flat(batch_size, seed, horizon=4):
    return Walk([batch_size[0] * batch_size[1]], seed, horizon)


def single(batch_size, seed, horizon=4):
    return Walk([], seed, horizon)
'''


@pytest.fixture
def user_cfg(tmp_path, monkeypatch):
    """Compose the user's exp through ``hydra.searchpath`` (the alternative to --config-dir), with
    their folder on sys.path; returns ``cfg(overrides) -> DictConfig``."""
    from hydra import compose, initialize_config_dir

    _folder(tmp_path)
    (tmp_path / "mymodule.py").write_text(textwrap.dedent(MODULE) + textwrap.dedent(BROKEN))
    monkeypatch.syspath_prepend(str(tmp_path))
    sys.modules.pop("mymodule", None)

    def cfg(overrides=()):
        with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base="1.3"):
            return compose(config_name="config",
                           overrides=[f"hydra.searchpath=[file://{tmp_path / 'conf'}]", "+exp=walk", *overrides])
    return cfg


def test_searchpath_composes_the_user_exp(user_cfg):
    from hcgl_torchrl.train import build

    env, agent = build(user_cfg())
    assert type(env).__name__ == "Walk" and list(env.batch_size) == [2, 3]
    assert agent.describe().startswith("Evaluation order")


@pytest.mark.parametrize("override,message", [
    ("env._target_=mymodule.no_seed",
     r"^env factory `mymodule.no_seed` does not accept 'seed': train calls it as "
     r"mymodule.no_seed\(batch_size=\[2, 3\], seed=0, horizon=...\); add the parameters"),
    ("+env.preset=small", r"^env factory `mymodule.make_env` does not accept 'preset': .*`- override /env: null`"),
    ("env._target_=mymodule.not_torchrl", r"^env factory `mymodule.not_torchrl` returned a \w+, not a TorchRL EnvBase"),
    ("env._target_=mymodule.wrong_batch",
     r"^env factory `mymodule.wrong_batch` returned batch size \[5\]; train needs \[runs, envs_per_run\] = \[2, 3\] "
     r"or \[runs \* envs_per_run\] = \[6\]:"),
    ("env._target_=mymodule.raises",
     r"^env factory `mymodule.raises` raised TypeError when called as mymodule.raises\(batch_size=\[2, 3\], seed=0, "
     r"horizon=...\): boom$"),
    ("env._target_=nomodule.make_env", r"^`env._target_` = 'nomodule.make_env' cannot be imported \(No module named "
                                       r"'nomodule'\); run from the folder that holds its module"),
    ("agent._target_=mymodule.no_agent", r"^`agent._target_` = 'mymodule.no_agent' cannot be imported"),
    ("gamma=null", r"^J needs a discount and the env \(Walk\) has no `gamma` attribute: set gamma=<discount> in the "
                   r"config or give the env a `gamma` attribute$"),
    ("observation_key=observation", r"^config key `observation_key` = 'observation' is not an observation of the "
                                    r"env; it has \['pos'\]"),
])
def test_contract_breaches_are_one_line_errors(user_cfg, override, message):
    from hcgl_torchrl.train import build

    with pytest.raises(ValueError, match=message) as e:
        build(user_cfg([override]))
    assert "\n" not in str(e.value)


def test_gamma_from_the_env_when_the_config_has_none(user_cfg, tmp_path):
    from hcgl_torchrl.train import run

    s = run(user_cfg(["gamma=null", "env._target_=mymodule.WalkGamma", "trainer.epochs=0"]), tmp_path / "run")
    # rewards 1, 3, 7, 15 (see J_WALK) discounted by the env's 0.9
    assert s["gamma"] == 0.9 and s["final"]["J_mean"] == pytest.approx(1 + 0.9 * 3 + 0.81 * 7 + 0.729 * 15)


@pytest.mark.parametrize("factory,runs,envs", [("flat", 2, 3), ("single", 1, 1)])
def test_flat_and_unbatched_envs_are_mapped_onto_runs(user_cfg, tmp_path, factory, runs, envs):
    """[R * E] and (for one run of one env) [] are the graph's run mapping's to lift to [R, E]."""
    pytest.importorskip("hcgl_torchrl.graph.runs")
    from hcgl_torchrl.train import build, run

    cfg = user_cfg([f"env._target_=mymodule.{factory}", f"runs={runs}", f"envs_per_run={envs}", "trainer.epochs=0"])
    assert list(build(cfg)[0].batch_size) == [runs, envs]
    s = run(cfg, tmp_path / "run")
    assert s["runs"] == runs and s["final"]["J_mean"] == pytest.approx(J_WALK) and s["final"]["L_mean"] == L_WALK


def test_env_gamma_reads_through_transforms_and_not_into_batched_envs(user_cfg):
    from torchrl.envs import SerialEnv, StepCounter, TransformedEnv

    import mymodule
    from hcgl_torchrl.train import env_gamma

    assert env_gamma(TransformedEnv(mymodule.WalkGamma([2]), StepCounter())) == 0.9
    assert env_gamma(mymodule.Walk([2])) is None
    # a SerialEnv forwards unknown attributes to its workers: getattr(env, "gamma") recurses without end
    with pytest.raises(RecursionError):
        getattr(SerialEnv(1, lambda: mymodule.Walk([])), "gamma")
    assert env_gamma(SerialEnv(1, lambda: mymodule.Walk([]))) is None


@pytest.mark.parametrize("value,key", [
    ("observation", "observation"), ("agent.pos", ("agent", "pos")),
    (["pixels", "agent.pos"], ["pixels", ("agent", "pos")]),
])
def test_observation_key_from_yaml(value, key):
    from hcgl_torchrl.train import observation_key

    assert observation_key(value) == key
