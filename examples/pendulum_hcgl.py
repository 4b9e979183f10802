"""A two-level HCGL agent on gymnasium's Pendulum-v1 (docs/tutorial.md, step 1).

C_H (Double DQN) picks one of five target angles; e turns it into the tracking error; C_L (a linear
Gaussian policy learnt by GPOMDP) tracks the target for 10 steps and is rewarded by the intrinsic
reward R_L = -(angle error^2 + 0.1 angular velocity^2); its alarm wakes C_H, which is rewarded by
R_H, the discounted sum of the environment's rewards since its decision.

    python examples/pendulum_hcgl.py --epochs 10        # prints J and L per epoch
"""
import argparse
import math

import gymnasium
import torch
from torchrl.envs import GymWrapper

from hcgl_torchrl import ACTION, REWARD, STATE, ControlBlock, ControlGraph, FunctionBlock, RewardAccumulator
from hcgl_torchrl.learners import GPOMDP, AdaptiveStep
from hcgl_torchrl.policies import GaussianPolicy
from hcgl_torchrl.runtime import Trainer
from hcgl_torchrl.value import DQNLearner, EpsilonGreedyModule

TARGETS = torch.tensor([-1.0, -0.5, 0.0, 0.5, 1.0])   # C_H's actions: target angles (rad, 0 = upright)


def tracking_error(obs, k):
    """[angle error wrapped to [-pi, pi), angular velocity] w.r.t. the target angle TARGETS[k]."""
    theta = torch.atan2(obs[..., 1:2], obs[..., 0:1])
    target = TARGETS.to(obs.dtype)[k[..., 0].long()].unsqueeze(-1)
    return torch.cat([torch.remainder(theta - target + math.pi, 2 * math.pi) - math.pi, obs[..., 2:3]], -1)


def make_env(batch_size=(2, 4), seed=0):
    """R * E Pendulum-v1 copies in one gymnasium vector env, batch [R * E]; compile(env, runs=R) maps
    it onto [R, E] (run r owns copies r * E .. r * E + E - 1)."""
    runs, envs_per_run = batch_size
    vec = gymnasium.vector.SyncVectorEnv([lambda: gymnasium.make("Pendulum-v1")] * (runs * envs_per_run),
                                         autoreset_mode=gymnasium.vector.AutoresetMode.SAME_STEP)
    env = GymWrapper(vec, device="cpu")
    env.set_seed(seed)
    return env


def high_level(runs, seed=0):
    """C_H's learner: Double DQN over the five targets, epsilon-greedy (its policy is dqn.policy)."""
    return DQNLearner(3, len(TARGETS), n_runs=runs, hidden=(64, 64), lr=1e-3, batch_size=64, initial_size=200,
                      target_update=100, double=True, gamma=0.99, seed=seed,
                      exploration=EpsilonGreedyModule(0.1, n_runs=runs, seed=seed + 1))


def pendulum_graph(dqn, low_policy, low_learner):
    g = ControlGraph()
    g.add("C_H", ControlBlock(dqn.policy, learner=dqn))
    g.add("e", FunctionBlock(tracking_error, split_inputs=True))
    g.add("C_L", ControlBlock(low_policy, learner=low_learner, horizon=10))
    g.add("R_L", FunctionBlock(lambda e: -(e[..., :1] ** 2 + 0.1 * e[..., 1:] ** 2)))
    g.add("R_H", RewardAccumulator("discounted", 0.99))
    g.data(STATE, "C_H").data(STATE, "e").data("C_H", "e").data("e", "C_L").data("C_L", ACTION)
    g.data("e", "R_L").reward("R_L", "C_L")
    g.data(REWARD, "R_H").alarm("C_L", "R_H").reward("R_H", "C_H").alarm("C_L", "C_H")
    return g


def make_agent(runs, seed=0):
    """C_L: a linear Gaussian tracker u ~ N(W' e, 0.5^2), learnt by GPOMDP every 10 induced episodes."""
    tracker = GaussianPolicy(2, 1, std=0.5, n_runs=runs, seed=seed + 2)
    return pendulum_graph(high_level(runs, seed), tracker, GPOMDP(tracker, n_episodes=10, step=AdaptiveStep(1e-2)))


def main(argv=None, agent_factory=make_agent, description=__doc__):
    p = argparse.ArgumentParser(description=description.splitlines()[0],
                                formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument("--runs", type=int, default=2)
    p.add_argument("--envs", type=int, default=4, help="environments per run")
    p.add_argument("--epochs", type=int, default=10)
    p.add_argument("--train-episodes", type=int, default=20)
    p.add_argument("--eval-episodes", type=int, default=4)
    p.add_argument("--seed", type=int, default=0)
    a = p.parse_args(argv)
    torch.set_num_threads(1)
    env = make_env((a.runs, a.envs), a.seed)
    agent = agent_factory(a.runs, a.seed).compile(env=env, runs=a.runs)
    trainer = Trainer(env, agent, train_episodes=a.train_episodes, eval_episodes=a.eval_episodes, gamma=0.99)
    history = [trainer.evaluate(0)] + [trainer.train_epoch(k) for k in range(1, a.epochs + 1)]
    for res in history:
        print(f"epoch {res.epoch}: J {res.J.mean():.1f} (per run {[round(float(j), 1) for j in res.J]}), "
              f"L {res.L.mean():.0f}")
    return trainer, history


if __name__ == "__main__":
    main()
