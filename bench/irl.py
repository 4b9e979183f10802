"""SOME-IRL wall time: ``python -m bench.irl`` (a benchmark, not a test).

1000 trajectories of stochastic LQR experts (2-D and 3-D, thesis §5.6.1: gains ~ N(Riccati gains,
1e-3 I), action std 0.01, start x0 = 10, horizon 50) are generated once; then, timed: phase 1 (per-
trajectory closed-form MLE and the Gaussian fit) and phase 2 (feature returns, the PGPE matrix with
the optimal baseline, the simplex QP in cvxpy), best of ``--repeats``.  The first cvxpy solve of a
shape compiles the problem (reported separately as ``first_call_s``); a sweep pays it once.  Also
times the MAP variant and the Hessian-SDP solve.  Last line: one JSON object.

Each dimension's row also says whether SOME-IRL (MLE + QP) met its target, ``within_target``: under
``TARGET_S`` seconds with ``||omega - omega*|| < TARGET_ERROR``; ``--check`` makes the exit status 1
when a row misses it (a regression check to run by hand, not a test: wall time depends on the machine).
"""
from __future__ import annotations

import argparse
import json
import math
import time

import torch

from bench.timing import best_of
from envs.lqr import LQREnv
from irl.experiments.common import rollout
from irl.experiments.lqr import LQRFeatures, expert_gains
from irl.features import feature_returns
from irl.models import DiagonalGainModel
from irl.phase1 import NormalWishartPrior, fit_gaussian, map_params, mle_params
from irl.phase2 import solve_some_irl, some_irl_terms

OMEGA = {2: [0.3, 0.7], 3: [0.2, 0.7, 0.1]}
TARGET_S, TARGET_ERROR = 1.0, 0.01


def demonstrations(dim: int, n: int, seed: int = 0):
    g = torch.Generator().manual_seed(seed)
    mu = expert_gains(dim, OMEGA[dim], 0.9)
    theta = mu + math.sqrt(1e-3) * torch.randn(n, dim, generator=g, dtype=torch.float64)
    env = LQREnv([1, n], dim=dim, dtype=torch.float64, seed=seed + 1)
    act = lambda x, t: theta * x + 0.01 * torch.randn(x.shape, generator=g, dtype=torch.float64)  # noqa: E731
    demos, _ = rollout(env, act, 50)
    return demos, mu


def pipeline(demos, dim: int, phase1: str = "mle", constraint: str = "none"):
    model, feats = DiagonalGainModel(dim), LQRFeatures(dim)
    d = demos
    if phase1 == "mle":
        theta = mle_params(model, d, 0.01)[0]
        mean, cov = fit_gaussian(theta)
    else:
        r = map_params(model, d, 0.01, NormalWishartPrior())
        theta, mean, cov = r.theta[0], r.mean[0], r.cov[0]
    Phi = feature_returns(d, feats, 0.9)[0]
    M, H = some_irl_terms(theta, Phi, mean, cov, hessian=constraint != "none")
    return solve_some_irl(M, H, Phi, constraint)


def main(argv=None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--n", type=int, default=1000)
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--check", action="store_true", help=f"exit status 1 unless SOME-IRL (MLE + QP) takes under "
                                                       f"{TARGET_S} s with ||omega - omega*|| < {TARGET_ERROR}")
    a = p.parse_args(argv)
    torch.set_num_threads(a.threads)
    out = {"n_trajectories": a.n, "threads": a.threads}
    for dim in (2, 3):
        demos, _ = demonstrations(dim, a.n)
        t0 = time.perf_counter()
        est = pipeline(demos, dim)
        first = time.perf_counter() - t0
        err = float((est.omega - torch.tensor(OMEGA[dim], dtype=torch.float64)).norm())
        row = {"first_call_s": round(first, 4),
               "mle_qp_s": round(best_of(lambda: pipeline(demos, dim), a.repeats), 4),
               "map_qp_s": round(best_of(lambda: pipeline(demos, dim, "map"), a.repeats), 4),
               "mle_hessian_sdp_s": round(best_of(lambda: pipeline(demos, dim, "mle", "hessian"), a.repeats), 4),
               "error": round(err, 5)}
        row["within_target"] = row["mle_qp_s"] < TARGET_S and err < TARGET_ERROR
        out[f"{dim}d"] = row
        print(f"{dim}-D LQR, {a.n} trajectories: SOME-IRL (MLE + QP) {row['mle_qp_s'] * 1e3:.1f} ms "
              f"(first call {row['first_call_s'] * 1e3:.0f} ms), MAP + QP {row['map_qp_s'] * 1e3:.1f} ms, "
              f"MLE + Hessian SDP {row['mle_hessian_sdp_s'] * 1e3:.1f} ms; ||omega - omega*|| = {err:.4f}")
    print(json.dumps(out))
    if a.check and not all(out[f"{dim}d"]["within_target"] for dim in (2, 3)):
        raise SystemExit(f"bench.irl: SOME-IRL missed its target (under {TARGET_S} s, error < {TARGET_ERROR}) "
                         f"in {[d for d in ('2d', '3d') if not out[d]['within_target']]}")
    return out


if __name__ == "__main__":
    main()
