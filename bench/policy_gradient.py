"""Cost of a policy-gradient update on tile features: ``python -m bench.policy_gradient`` (a benchmark,
not a test).

The shape of the Ghavamzadeh agent's subtask learners (docs/ship_steering_big.md): 5 runs x 50
induced episodes per update, up to 150 decisions, a diagonal Gaussian with 750 tile features and 1
action (751 parameters).  Each line is a ratio in one process (absolute timings move with the load):

- ``GPOMDP.estimate`` (chunked over the parameter components) against the same estimator written as
  one pass over ``[R, n, T, P]``, and their largest difference;
- ``per_run_linear`` (one GEMM over every run's weights) against gathering each row's weights, for
  the 50k-row score at an update and for a 1000-row control cycle.

Last line: one JSON object.
"""
from __future__ import annotations

import argparse
import json

import torch

from bench.timing import best_of
from hcgl_torchrl.learners import GPOMDP
from hcgl_torchrl.learners.buffer import EpisodeBatch
from hcgl_torchrl.learners.policy_gradient import _ratio
from hcgl_torchrl.policies.base import per_run_linear


def one_pass_estimate(batch: EpisodeBatch) -> torch.Tensor:
    """GPOMDP with the per-step, per-component baseline, every term over the whole ``[R, n, T, P]``."""
    m = batch.mask.unsqueeze(-1).to(batch.reward.dtype)
    c = torch.cumsum(batch.fields["score"] * m, 2) * m
    dr = (batch.discount * batch.reward).unsqueeze(-1)
    b = _ratio((c * c * dr).sum(1), (c * c).sum(1))
    return (c * (dr - b.unsqueeze(1)) * m).sum(2).mean(1)


def random_batch(R, n, T, P, seed=0) -> EpisodeBatch:
    g = torch.Generator().manual_seed(seed)
    length = torch.randint(20, T + 1, (R, n), generator=g)
    mask = torch.arange(T).expand(R, n, T) < length.unsqueeze(-1)
    score = torch.randn(R, n, T, P, generator=g, dtype=torch.float64) * mask.unsqueeze(-1)
    reward = torch.randn(R, n, T, generator=g, dtype=torch.float64) * mask
    discount = torch.where(mask, 0.99 ** torch.arange(T, dtype=torch.float64), torch.zeros((), dtype=torch.float64))
    return EpisodeBatch(ready=torch.ones(R, dtype=torch.bool), reward=reward, discount=discount, mask=mask,
                        length=length, fields={"score": score})


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--episodes", type=int, default=50)
    ap.add_argument("--steps", type=int, default=150)
    ap.add_argument("--features", type=int, default=750)
    ap.add_argument("--reps", type=int, default=3)
    ap.add_argument("--threads", type=int, default=1)
    args = ap.parse_args(argv)
    torch.set_num_threads(args.threads)
    R, n, T, F = args.runs, args.episodes, args.steps, args.features
    batch = random_batch(R, n, T, F + 1)
    learner = GPOMDP.__new__(GPOMDP)   # the estimator reads only the batch
    t_ref = best_of(lambda: one_pass_estimate(batch), args.reps)
    t_new = best_of(lambda: learner.estimate(batch), args.reps)
    diff = float((one_pass_estimate(batch) - learner.estimate(batch)).abs().max())
    out = {"estimate": {"one_pass_s": t_ref, "chunked_s": t_new, "speedup": t_ref / t_new, "max_abs_diff": diff}}
    print(f"GPOMDP.estimate [R={R}, n={n}, T={T}, P={F + 1}]: one pass {t_ref:.3f} s, chunked {t_new:.3f} s, "
          f"x{t_ref / t_new:.2f}, max |diff| {diff:.1e}")
    g = torch.Generator().manual_seed(1)
    W = torch.randn(R, F, 1, generator=g, dtype=torch.float64)
    for N in (R * n * 200, R * 200):
        phi = torch.rand(N, F, generator=g, dtype=torch.float64)
        r = torch.randint(0, R, (N,), generator=g)
        t_gather = best_of(lambda: torch.einsum("nf,nfk->nk", phi, W[r]), args.reps)
        t_gemm = best_of(lambda: per_run_linear(phi, W, r), args.reps)
        out[f"linear_N{N}"] = {"gather_s": t_gather, "per_run_linear_s": t_gemm, "speedup": t_gather / t_gemm}
        print(f"mean phi @ W[run] [N={N}, F={F}, R={R}]: gather {1e3 * t_gather:.2f} ms, per_run_linear "
              f"{1e3 * t_gemm:.2f} ms, x{t_gather / t_gemm:.2f}")
    print(json.dumps(out))


if __name__ == "__main__":
    main()
