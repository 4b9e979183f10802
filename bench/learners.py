"""Learner wall time and quality: ``python -m bench.learners`` (a benchmark, not a test).

GPOMDP on the 2-D LQR (A = B = Q = R = I, gamma 0.9, horizon 50, start x0 = (10, 10)), Gaussian
policy ``u = W'x + 0.1 eps`` starting at ``W = 0``, adaptive step eps = 1e-2 (thesis §3.9.1), 30
iterations of 100 episodes per run, for R = 1 and R = 100 runs (all runs in one batched env
``[R, 100]``, standalone :class:`~hcgl_torchrl.learners.EpisodeRunner`).  Reports the wall time and
the final J of the learned mean gain (exact finite-horizon return of ``u = W'x``) against the
Riccati-optimal gain (``scipy.linalg.solve_discrete_are``).  Last line: one JSON object.
"""
from __future__ import annotations

import argparse
import json
import time

import torch

from envs.lqr import LQREnv, linear_policy_return
from envs.lqr import riccati_gain as lqr_riccati_gain
from hcgl_torchrl.learners import GPOMDP, AdaptiveStep, EpisodeRunner
from hcgl_torchrl.policies import GaussianPolicy

GAMMA, HORIZON, X0 = 0.9, 50, 10.0


def riccati_gain(dim: int = 2, gamma: float = GAMMA) -> torch.Tensor:
    """``K`` of the optimal ``u = -K x`` for A = B = Q = R = I."""
    eye = torch.eye(dim, dtype=torch.float64)
    return lqr_riccati_gain(eye, eye, eye, eye, gamma)


def exact_J(M: torch.Tensor, horizon: int = HORIZON, gamma: float = GAMMA) -> torch.Tensor:
    """Return of the deterministic ``u = M x`` (``M [..., d, d]``) from x0 = (10, ..., 10)."""
    return linear_policy_return(M, X0, horizon, gamma)


def run(R: int, iterations: int = 30, episodes: int = 100, seed: int = 0) -> dict:
    env = LQREnv([R, episodes], dtype=torch.float64, seed=seed)
    policy = GaussianPolicy(2, 2, std=0.1, n_runs=R, seed=seed + 1)
    learner = GPOMDP(policy, n_episodes=episodes, step=AdaptiveStep(1e-2), gamma=GAMMA)
    runner = EpisodeRunner(env, policy, block="C")
    t0 = time.perf_counter()
    for _ in range(iterations):
        stats = learner.observe(runner.run())
    wall = time.perf_counter() - t0
    J = exact_J(policy.W.detach().transpose(-1, -2))          # u = W'x
    J_opt = float(exact_J(-riccati_gain()))
    gap = (J - J_opt).abs() / abs(J_opt)
    return {"R": R, "wall_s": round(wall, 3), "J_final_mean": float(J.mean()), "J_final_std": float(J.std()) if R > 1 else 0.0,
            "J_riccati": J_opt, "rel_gap_mean": float(gap.mean()), "rel_gap_max": float(gap.max()),
            "J_sampled_last": float(stats["J"].mean()), "env_steps": R * episodes * HORIZON * iterations}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--runs", type=int, nargs="+", default=[1, 100])
    ap.add_argument("--iterations", type=int, default=30)
    ap.add_argument("--threads", type=int, default=1)
    args = ap.parse_args(argv)
    torch.set_num_threads(args.threads)
    out = {}
    for R in args.runs:
        res = run(R, args.iterations)
        print(f"GPOMDP LQR-2D R={R:4d}: {res['wall_s']:6.2f} s wall, final J {res['J_final_mean']:.2f} "
              f"(Riccati {res['J_riccati']:.2f}, mean gap {100 * res['rel_gap_mean']:.2f}%, max gap "
              f"{100 * res['rel_gap_max']:.2f}%), {res['env_steps'] / res['wall_s']:.0f} env steps/s")
        out[f"R{R}"] = res
    print(json.dumps(out))


if __name__ == "__main__":
    main()
