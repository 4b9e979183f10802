"""Scripted pure-pursuit predators on the prey-predator environment (no learning, no graph).

    python docs/figures/prey_pursuit.py [--episodes 2000] [--seed 7]

Each predator drives at full speed ``v = 1`` and steers toward the prey, ``omega = clip(k * heading
error)``, from the same start states, under both readings of A.5's wall rule
(``PreyPredatorParams.wall_turn``) and under the original code's prey (``prey_policy="orig"``).
Prints, per predator and reading: J, L, the share of episodes that reach the 500-step horizon (prey
never caught), the mean length of the others, and the share of the horizon episodes that end without
line of sight (an obstacle between the two robots).  Used by docs/prey_predator.md, "Where the
length goes" and "The original code's prey and low-level units".
"""
from __future__ import annotations

import argparse

import torch

from envs import PreyPredatorEnv
from envs._base import wrap_angle


def pursuit_episodes(env: PreyPredatorEnv, start: torch.Tensor, gain: float):
    """J, L ``[N]`` and the final states of pure pursuit with gain ``gain`` from ``start [N, 6]``."""
    p = env.params
    s, n = start.clone(), start.shape[0]
    alive = torch.ones(n, dtype=torch.bool)
    J = torch.zeros(n, dtype=start.dtype)
    L = torch.full((n,), p.horizon)
    for t in range(p.horizon):
        err = wrap_angle(torch.atan2(s[:, 4] - s[:, 1], s[:, 3] - s[:, 0]) - s[:, 2])
        a = torch.stack([torch.ones_like(err), (gain * err).clamp(-p.predator_omega_max, p.predator_omega_max)], -1)
        nxt, r, term = env._dynamics(s, a)
        J += torch.where(alive, p.gamma ** t * r[:, 0], torch.zeros_like(J))
        caught = term[:, 0] & alive
        L = torch.where(caught, torch.full_like(L, t + 1), L)
        alive &= ~caught
        s = torch.where(alive.unsqueeze(-1), nxt, s)
    return J, L.to(start.dtype), s


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--episodes", type=int, default=2000)
    ap.add_argument("--seed", type=int, default=7)
    a = ap.parse_args(argv)
    torch.set_num_threads(1)
    start = PreyPredatorEnv([a.episodes], seed=a.seed, dtype=torch.float64)._initial_state((a.episodes,))
    print("reading  gain  J       L      at horizon  L of the others  horizon ends without line of sight")
    readings = {"along": {"prey_policy": "text", "wall_turn": "along"},
                "back": {"prey_policy": "text", "wall_turn": "back"}, "orig": {"prey_policy": "orig"}}
    for reading, prey in readings.items():
        env = PreyPredatorEnv([a.episodes], dtype=torch.float64, **prey)
        for gain in (1.0, 3.0, 10.0):
            J, L, end = pursuit_episodes(env, start, gain)
            h = L >= env.params.horizon
            blind = (~env.line_of_sight(end[h])).double().mean() if h.any() else torch.tensor(0.0)
            print(f"{reading:7s}  {gain:4.0f}  {J.mean():6.1f}  {L.mean():5.1f}  {100 * h.double().mean():9.1f}%  "
                  f"{L[~h].mean():15.1f}  {100 * blind:10.1f}%")


if __name__ == "__main__":
    main()
