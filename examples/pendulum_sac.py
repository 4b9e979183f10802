"""The Pendulum-v1 agent of ``pendulum_hcgl.py`` with a SAC low level (docs/tutorial.md, step 3).

Only C_L changes: its policy and learner come from TorchRL's ``SACLoss`` through the loss learner
(``sac_learner``: per-run stacked networks, a replay buffer of C_L's induced transitions, SMDP
``gamma^N`` targets); the rest of the graph is the one of ``pendulum_hcgl.py``.

    python examples/pendulum_sac.py --epochs 10
"""
import argparse
import sys
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))

from pendulum_hcgl import TARGETS, make_env, tracking_error  # noqa: E402
from hcgl_torchrl import ACTION, REWARD, STATE, ControlBlock, ControlGraph, FunctionBlock, RewardAccumulator  # noqa: E402
from hcgl_torchrl.learners.torchrl_loss import sac_learner  # noqa: E402
from hcgl_torchrl.runtime import Trainer  # noqa: E402
from hcgl_torchrl.value import DQNLearner, EpsilonGreedyModule  # noqa: E402


def make_agent(runs, seed=0):
    dqn = DQNLearner(3, len(TARGETS), n_runs=runs, hidden=(64, 64), lr=1e-3, batch_size=64, initial_size=200,
                     target_update=100, double=True, gamma=0.99, seed=seed,
                     exploration=EpsilonGreedyModule(0.1, n_runs=runs, seed=seed + 1))
    sac = sac_learner(2, [-2.0], [2.0], runs, hidden=(64, 64), alpha=0.1, lr=1e-3, batch_size=128,
                      initial_size=500, updates_per_decision=0.5, gamma=0.99, seed=seed + 2)
    g = ControlGraph()
    g.add("C_H", ControlBlock(dqn.policy, learner=dqn))
    g.add("e", FunctionBlock(tracking_error, split_inputs=True))
    g.add("C_L", ControlBlock(sac.policy, learner=sac, horizon=10))
    g.add("R_L", FunctionBlock(lambda e: -(e[..., :1] ** 2 + 0.1 * e[..., 1:] ** 2)))
    g.add("R_H", RewardAccumulator("discounted", 0.99))
    g.data(STATE, "C_H").data(STATE, "e").data("C_H", "e").data("e", "C_L").data("C_L", ACTION)
    g.data("e", "R_L").reward("R_L", "C_L")
    g.data(REWARD, "R_H").alarm("C_L", "R_H").reward("R_H", "C_H").alarm("C_L", "C_H")
    return g


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--runs", type=int, default=2)
    p.add_argument("--envs", type=int, default=4, help="environments per run")
    p.add_argument("--epochs", type=int, default=10)
    p.add_argument("--train-episodes", type=int, default=20)
    p.add_argument("--eval-episodes", type=int, default=4)
    p.add_argument("--seed", type=int, default=0)
    a = p.parse_args(argv)
    torch.set_num_threads(1)
    env = make_env((a.runs, a.envs), a.seed)
    agent = make_agent(a.runs, a.seed).compile(env=env, runs=a.runs)
    trainer = Trainer(env, agent, train_episodes=a.train_episodes, eval_episodes=a.eval_episodes, gamma=0.99)
    history = [trainer.evaluate(0)] + [trainer.train_epoch(k) for k in range(1, a.epochs + 1)]
    for res in history:
        print(f"epoch {res.epoch}: J {res.J.mean():.1f} (per run {[round(float(j), 1) for j in res.J]}), "
              f"L {res.L.mean():.0f}")
    return trainer, history


if __name__ == "__main__":
    main()
