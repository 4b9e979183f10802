"""Record the Pendulum agent's evaluation episodes and recover C_L's reward offline (docs/tutorial.md, step 4).

Trains the two-level agent of ``pendulum_hcgl.py``, saves the last evaluation epoch as a
``transitions/`` replay-buffer folder (the format ``train.py`` writes) and runs the IRL command line
on C_L's data: its input ``x = [angle error, angular velocity]`` and output ``u``, one trajectory per
environment episode, each run's tracker one expert.  The reward features are
``phi(x) = [-e^2, -v^2]`` (``examples/conf/irl/pendulum_tracking.yaml``), so the intrinsic reward
the agent was trained on, ``R_L = -(e^2 + 0.1 v^2)``, is ``phi . omega`` with
``omega = [10/11, 1/11]`` on the simplex.

    python examples/pendulum_irl.py --epochs 20 --out outputs/pendulum_irl
"""
import argparse
import sys
from pathlib import Path

import torch
from torch import nn

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))      # pendulum_hcgl, and this module for the features YAML

import pendulum_hcgl  # noqa: E402
from hcgl_torchrl.runtime import Trainer  # noqa: E402
from hcgl_torchrl.runtime.outputs import RunDir  # noqa: E402


class TrackingFeatures(nn.Module):
    """``phi(x, u, x') = [-x_0^2, -x_1^2]`` of C_L's input ``x = [angle error, angular velocity]``."""

    n_features = in_dim = 2

    def forward(self, x, u, x_next):
        return -(x ** 2)


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0],
                                formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument("--runs", type=int, default=4)
    p.add_argument("--envs", type=int, default=4)
    p.add_argument("--epochs", type=int, default=20)
    p.add_argument("--train-episodes", type=int, default=20)
    p.add_argument("--eval-episodes", type=int, default=4)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", default="outputs/pendulum_irl")
    a = p.parse_args(argv)
    torch.set_num_threads(1)
    env = pendulum_hcgl.make_env((a.runs, a.envs), a.seed)
    agent = pendulum_hcgl.make_agent(a.runs, a.seed).compile(env=env, runs=a.runs)
    trainer = Trainer(env, agent, train_episodes=a.train_episodes, eval_episodes=a.eval_episodes, gamma=0.99)
    for epoch in range(1, a.epochs + 1):
        res = trainer.train_epoch(epoch, keep_batches=epoch == a.epochs)
    print(f"epoch {res.epoch}: J {res.J.mean():.1f}, L {res.L.mean():.0f}")
    data = RunDir(a.out).save_transitions(trainer.last_eval_batches)
    cmd = ["--data", str(data), "--features", str(HERE / "conf" / "irl" / "pendulum_tracking.yaml"),
           "--gamma", "0.99", "--obs-key", "hcgl.C_L.in", "--action-key", "hcgl.C_L.out",
           "--next-obs-key", "hcgl.C_L.in", "--out", str(Path(a.out) / "irl")]
    print(f"PYTHONPATH={HERE} python -m irl.cli " + " ".join(cmd))   # the features YAML names this module
    from irl.cli import main as irl_main

    return irl_main(cmd)


if __name__ == "__main__":
    sys.exit(main())
