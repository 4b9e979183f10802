"""SAC through the loss learner on gymnasium ``Pendulum-v1``: one control block, R runs in one process.

    python bench/sac_pendulum.py                 # R = 4 runs in one process
    python bench/sac_pendulum.py --compare       # ... then 4 processes of R = 1 (seeds 0..3), wall ratio
    python bench/sac_pendulum.py --epochs 1 --train-episodes 1   # a quick smoke run

The graph is the flat one: ``state -> C -> action``, the env reward on C's reward edge, C a
``ControlBlock(learner.policy, learner)`` with :func:`~hcgl_torchrl.learners.torchrl_loss.sac_learner`.
Each epoch of the project's :class:`~hcgl_torchrl.runtime.Trainer` runs ``--train-episodes`` episodes
of 200 steps per run with learning on, then ``--eval-episodes`` with learning off (the policy acts
with the mean action); J is the undiscounted evaluation return (``gamma=1`` in the Trainer).  Run
``r`` of the R-run process starts from the networks of the 1-run process with ``seed = r``.
"""
from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import gymnasium as gym  # noqa: E402
import torch  # noqa: E402
from torchrl.envs import GymWrapper  # noqa: E402

from hcgl_torchrl import ACTION, REWARD, STATE, ControlBlock, ControlGraph  # noqa: E402
from hcgl_torchrl.learners.torchrl_loss import sac_learner  # noqa: E402
from hcgl_torchrl.runtime.trainer import Trainer  # noqa: E402


def make_env(R: int, seed: int, device="cpu"):
    """``[R]`` gymnasium vector env (one Pendulum-v1 per run); ``compile(env, runs=R)`` maps it to ``[R, 1]``.
    ``device``: where TorchRL puts its outputs (gymnasium itself steps on the CPU)."""
    vec = gym.vector.SyncVectorEnv([lambda: gym.make("Pendulum-v1")] * R,
                                   autoreset_mode=gym.vector.AutoresetMode.SAME_STEP)
    env = GymWrapper(vec, device=device)
    env.set_seed(seed)
    return env


def run(R: int, seed: int, a, device="cpu") -> dict:
    torch.set_num_threads(1)
    torch.manual_seed(seed)
    env = make_env(R, seed, device)
    L = sac_learner(3, [-2.0], [2.0], R, hidden=tuple(a.hidden), seed=seed, alpha=a.alpha, lr=a.lr,
                    batch_size=a.batch_size, initial_size=a.initial_size, updates_per_decision=a.utd, gamma=0.99)
    g = ControlGraph()
    g.add("C", ControlBlock(L.policy, learner=L))
    g.data(STATE, "C").data("C", ACTION).reward(REWARD, "C")
    agent = g.compile(env=env, runs=R).to(device)   # networks, optimisers, replay storage (docs/device.md)
    tr = Trainer(env, agent, train_episodes=a.train_episodes, eval_episodes=a.eval_episodes, steps_per_batch=50,
                 gamma=1.0)
    t0 = time.perf_counter()
    curve = []
    for epoch in range(1, a.epochs + 1):
        res = tr.train_epoch(epoch)
        curve.append(res.J.tolist())
        if not a.quiet:
            print(f"  R={R} seed={seed} epoch {epoch}: J per run {[round(j, 1) for j in res.J.tolist()]} "
                  f"({time.perf_counter() - t0:.0f} s)", flush=True)
    return {"R": R, "seed": seed, "J_final": curve[-1], "curve": curve,
            "train_steps_per_run": a.epochs * a.train_episodes * 200, "env_steps_total": tr.env_steps,
            "updates": L.n_updates, "wall_s": time.perf_counter() - t0}


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--runs", type=int, default=4)
    p.add_argument("--epochs", type=int, default=10)
    p.add_argument("--train-episodes", type=int, default=10, help="200-step episodes per run and epoch")
    p.add_argument("--eval-episodes", type=int, default=3)
    p.add_argument("--hidden", type=int, nargs="+", default=[64, 64])
    p.add_argument("--alpha", type=float, default=0.1)
    p.add_argument("--lr", type=float, default=1e-3)
    p.add_argument("--batch-size", type=int, default=128)
    p.add_argument("--initial-size", type=int, default=1000)
    p.add_argument("--utd", type=float, default=0.5, help="gradient steps per env step")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--compare", action="store_true", help="also run --runs processes of R = 1 and print the wall ratio")
    p.add_argument("--child-runs", type=int, default=None, help=argparse.SUPPRESS)   # a child of --compare
    p.add_argument("--quiet", action="store_true")
    a = p.parse_args()
    if a.child_runs is not None:
        print(json.dumps(run(a.child_runs, a.seed, a)))
        return
    if not a.compare:
        one = run(a.runs, a.seed, a)
        _report(f"R={a.runs} in one process", one, a)
        return
    # both sides as fresh processes, timed from launch to exit (imports and set-up included)
    argv = [sys.executable, __file__, "--quiet", *[x for x in sys.argv[1:] if x != "--compare"]]
    t0 = time.perf_counter()
    one = json.loads(subprocess.run(argv + ["--child-runs", str(a.runs)], stdout=subprocess.PIPE, text=True,
                                    check=True).stdout.strip().splitlines()[-1])
    wall_one = time.perf_counter() - t0
    _report(f"R={a.runs} in one process", one, a)
    t0 = time.perf_counter()
    procs = [subprocess.Popen(argv + ["--child-runs", "1", "--seed", str(a.seed + r)], stdout=subprocess.PIPE,
                              text=True) for r in range(a.runs)]
    outs = [json.loads(pr.communicate()[0].strip().splitlines()[-1]) for pr in procs]
    wall_many = time.perf_counter() - t0
    Js = [o["J_final"][0] for o in outs]
    print(f"{a.runs} processes of R=1 (seeds {a.seed}..{a.seed + a.runs - 1}, concurrently): final returns "
          f"{[round(j, 1) for j in Js]}, mean {sum(Js) / len(Js):.1f}")
    print(f"wall from launch to exit: {wall_one:.0f} s (one process) against {wall_many:.0f} s ({a.runs} processes); "
          f"ratio {wall_one / wall_many:.2f}")


def _report(what, res, a):
    J = torch.tensor(res["J_final"])
    print(f"{what}: final evaluation return per run {[round(j, 1) for j in res['J_final']]}, mean {J.mean():.1f}; "
          f"{res['train_steps_per_run']} training env steps per run ({res['env_steps_total']} env steps in all, "
          f"evaluation included), {res['updates']} updates, {res['wall_s']:.0f} s in the training loop")


if __name__ == "__main__":
    main()
