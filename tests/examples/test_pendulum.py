"""The tutorial's examples (examples/, docs/tutorial.md) on tiny budgets, with values derived by hand.

Pendulum-v1 runs 200 steps per episode.  C_L (horizon 10) decides every cycle and ends an induced
episode at cycles 10, 21, 32, ... (its 11th decision; docs/graph.md "The horizon counter"), so C_H,
woken by that alarm, decides at cycles 0, 11, ..., 198: 19 decisions per episode, each closing 11
steps later except the last, closed by the end of the episode after 2 steps.  C_L's decisions at
cycles 10 + 11k (k = 0..17) end episodes and start no transition: 200 - 18 = 182 transitions.
"""
import json
import math
import subprocess
import sys
from pathlib import Path

import pytest
import torch

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"
sys.path.insert(0, str(EXAMPLES))

import pendulum_hcgl  # noqa: E402

TINY = ["--runs", "2", "--envs", "2", "--epochs", "1", "--train-episodes", "1", "--eval-episodes", "1"]


@pytest.fixture(scope="module")
def hcgl_run():
    trainer, history = pendulum_hcgl.main(TINY)
    return trainer, history


def _first_episode_returns(batches, gamma):
    """Discounted return of each env's first episode, from the raw rewards of the kept batches."""
    data = torch.cat(batches, dim=-1)                       # [R, E, T]
    r = data["next", "reward"][..., 0].double()
    done = data["next", "done"][..., 0]
    first_end = done.float().argmax(-1)                     # index of each env's first done step
    t = torch.arange(r.shape[-1])
    w = torch.where(t <= first_end.unsqueeze(-1), gamma ** t.double(), torch.zeros(()).double())
    return (w * r).sum(-1)


def test_hcgl_decision_schedule_and_J(hcgl_run):
    trainer, history = hcgl_run
    assert [h.epoch for h in history] == [0, 1]
    trainer.eval_episodes = 2                                 # the first episode of both envs of a run
    res = trainer.evaluate(2, keep_batches=True)
    assert res.L.tolist() == [200.0, 200.0]
    # J of each run is the mean over its envs' first episodes of sum_t 0.99^t r_{t+1}
    expected = _first_episode_returns(trainer.last_eval_batches, 0.99).mean(-1)
    torch.testing.assert_close(res.J.double(), expected, rtol=1e-5, atol=1e-3)
    agent = trainer.agent
    agent.reset_induced()
    data = agent.induced(torch.cat(trainer.last_eval_batches, dim=-1))
    tr = data["C_H"].transitions
    first = tr["t"] < 200                                     # the first episode of every env
    per_env = torch.bincount(tr["batch_index"][first, 0] * 2 + tr["batch_index"][first, 1], minlength=4)
    assert per_env.tolist() == [19, 19, 19, 19]
    steps = tr["n_steps"][first & (tr["batch_index"][:, 0] == 0) & (tr["batch_index"][:, 1] == 0)]
    assert steps.tolist() == [11] * 18 + [2]
    low = data["C_L"].transitions
    low_first = (low["t"] < 200) & (low["batch_index"][:, 0] == 1) & (low["batch_index"][:, 1] == 1)
    assert int(low_first.sum()) == 182


def test_sac_low_level_buffers_every_transition():
    import pendulum_sac

    trainer, _ = pendulum_hcgl.main(TINY, agent_factory=pendulum_sac.make_agent)
    sac = trainer.agent.block("C_L").learner
    # one training episode of 200 steps per env (the phase stops at its quota, batches of 100 steps):
    # 182 C_L transitions per env, 2 envs per run, in each run's replay buffer
    assert sac.buffer.counts.tolist() == [364, 364]
    assert sac.n_updates == 0                                 # initial_size 500 is not reached


def test_irl_recovery_writes_reward(tmp_path, capsys):
    import pendulum_irl

    rc = pendulum_irl.main(["--runs", "2", "--envs", "2", "--epochs", "1", "--train-episodes", "1",
                            "--eval-episodes", "2", "--out", str(tmp_path)])
    assert rc == 0
    report = json.loads((tmp_path / "irl" / "reward.json").read_text())
    # 2 evaluation episodes per run: the 2 envs' first, run side by side, 200 steps each (2 x 2 in all)
    assert report["n_trajectories"] == 4 and report["horizon"] == 200
    w = report["reward"]["omega"]
    assert len(w) == 2 and min(w) >= 0 and math.isclose(sum(w), 1.0, abs_tol=1e-6)


def test_user_config_sweep(tmp_path):
    cmd = [sys.executable, "-m", "hcgl_torchrl.train", "--config-dir", "conf", "-m", "+exp=pendulum_hcgl",
           "seed=0,1", "runs=1", "envs_per_run=2", "trainer.epochs=1", "trainer.train_episodes=1",
           "trainer.eval_episodes=1", "progress=false", f"hydra.sweep.dir={tmp_path}"]
    out = subprocess.run(cmd, cwd=EXAMPLES, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    for job in ("0", "1"):
        s = json.loads((tmp_path / job / "summary.json").read_text())
        assert s["name"] == "pendulum_hcgl" and s["final"]["L_mean"] == 200.0
        assert (tmp_path / job / "transitions").is_dir()
    assert out.stdout.count("pendulum_hcgl: final J") == 2


def _train(args, cwd):
    return subprocess.Popen([sys.executable, "-m", "hcgl_torchrl.train", "--config-dir", "conf", *args], cwd=cwd,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


@pytest.mark.slow
def test_sac_run_killed_and_resumed_is_exact(tmp_path):
    """SIGKILL during epoch 2 of the SAC-low-level agent, then resume=: the same metrics.csv (J, L and
    every learner statistic) as the uninterrupted run: gymnasium's envs, their numpy generators,
    SAC's networks, optimiser, replay buffer and owned random streams come back from the checkpoint.
    The kill lands before or after last.pt is epoch 1's: the next test covers the latter for sure."""
    import signal
    import time

    args = ["+exp=pendulum_sac", "runs=2", "envs_per_run=1", "trainer.epochs=2", "trainer.train_episodes=1",
            "trainer.eval_episodes=1", "agent.initial_size=100", "progress=false"]
    full, part = tmp_path / "full", tmp_path / "part"
    out = _train([*args, f"hydra.run.dir={full}"], EXAMPLES).communicate(timeout=300)[0]
    assert (full / "summary.json").is_file(), out[-2000:]
    p = _train([*args, f"hydra.run.dir={part}"], EXAMPLES)
    ck, t0 = part / "checkpoints" / "epoch_0001.pt", time.time()
    while not ck.exists() and p.poll() is None and time.time() - t0 < 300:
        time.sleep(0.05)
    p.send_signal(signal.SIGKILL)
    p.communicate()
    assert not (part / "summary.json").exists(), "the run ended before the kill"
    p = _train([f"resume={part}", f"hydra.run.dir={tmp_path / 'resume_log'}"], EXAMPLES)
    out = p.communicate(timeout=300)[0]
    assert p.returncode == 0, out[-2000:]
    metrics = (full / "metrics.csv").read_text()
    assert "C_L/loss_qvalue" in metrics.splitlines()[0]
    assert [r.split(",")[-1] for r in metrics.splitlines()[-2:]] != ["", ""]   # SAC did update
    assert (part / "metrics.csv").read_text() == metrics


@pytest.mark.slow
def test_sac_resume_after_updates_is_exact(tmp_path):
    """Epoch 2 re-run from epoch 1's checkpoint, taken after SAC's updates, equals the uninterrupted
    run (TorchRL's loss caches detached views of its parameters: they are not restored as copies)."""
    args = ["+exp=pendulum_sac", "runs=2", "envs_per_run=1", "trainer.epochs=2", "trainer.train_episodes=1",
            "trainer.eval_episodes=1", "agent.initial_size=100", "progress=false"]
    full = tmp_path / "full"
    out = _train([*args, f"hydra.run.dir={full}"], EXAMPLES).communicate(timeout=300)[0]
    metrics = (full / "metrics.csv").read_text()
    p = _train([f"resume={full}", "resume_epoch=1", f"hydra.run.dir={full}"], EXAMPLES)
    out = p.communicate(timeout=300)[0]
    assert p.returncode == 0, out[-2000:]
    assert (full / "metrics.csv").read_text() == metrics
