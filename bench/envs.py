"""Environment throughput: ``python -m bench.envs`` (a benchmark, not a test).

For every environment it measures environment steps per second through
  (a) the gymnasium single-environment view (``gymnasium.make("hcgl/...")``),
  (b) the TorchRL env's ``rollout`` (random actions from the action spec) at E = 1, 64 and 4096,
  (c) a tight ``env._step`` loop at E = 4096 (actions drawn once, state fed back),
  (d) the cost of the finite-action check (``check_finite``): blocks of steps with the check on and
      off in turn, on the ``_step`` loop at E = 1 and 4096 and on ``rollout`` at E = 64;
      ``check_us_*`` = microseconds added per step, ``check_cost_*`` = time per step with / without
      (1.0: free),
and the ratio of the best batched figure to (a).  ``--no-check-finite`` turns the check off in
(a)-(c).  The last line printed is one JSON object keyed by
environment name.  Absolute figures move with the load on the cores: compare ratios from one run.
"""
from __future__ import annotations

import argparse
import json
import time

import gymnasium as gym
import torch
from tensordict import TensorDict

import envs  # noqa: F401  (registers the gymnasium ids)
from envs.gym_api import GYM_IDS

#: bench name -> (gymnasium id, constructor kwargs)
ENVS = {
    "lqr": ("hcgl/LQR-v0", {}),
    "nls": ("hcgl/NLS-v0", {}),
    "ship_steering": ("hcgl/ShipSteering-v0", {"preset": "small"}),
    "segway": ("hcgl/Segway-v0", {}),
    "prey_predator": ("hcgl/PreyPredator-v0", {}),
}


def _env_cls(gym_id):
    import importlib

    module, name = GYM_IDS[gym_id]
    return getattr(importlib.import_module(module), name)


def _timed(fn, seconds: float, min_iters: int = 3) -> float:
    """Calls ``fn`` (which returns the number of env steps it did) until ``seconds`` pass; steps/s."""
    fn()  # warm-up
    steps, n, t0 = 0, 0, time.perf_counter()
    while n < min_iters or time.perf_counter() - t0 < seconds:
        steps += fn()
        n += 1
    return steps / (time.perf_counter() - t0)


def bench_gym(gym_id, kwargs, seconds):
    env = gym.make(gym_id, **kwargs)
    env.reset(seed=0)
    actions = [env.action_space.sample() for _ in range(256)]

    def run():
        for a in actions:
            _, _, term, trunc, _ = env.step(a)
            if term or trunc:
                env.reset()
        return len(actions)

    return _timed(run, seconds)


def bench_rollout(cls, kwargs, E, seconds, T=100):
    env = cls([E], seed=0, **kwargs)

    def run():
        env.rollout(T, break_when_any_done=False)
        return E * T

    return _timed(run, seconds)


def bench_step_loop(cls, kwargs, E, seconds, T=200):
    env = cls([E], seed=0, **kwargs)
    td0 = env.reset()
    actions = torch.stack([env.action_spec.rand() for _ in range(16)])

    def run():
        td = TensorDict({"observation": td0["observation"], "t": td0["t"]}, batch_size=[E])
        with torch.no_grad():
            for i in range(T):
                td.set("action", actions[i % 16])
                out = env._step(td)
                td = TensorDict({"observation": out.get("observation"), "t": out.get("t")},
                                batch_size=[E])
        return E * T

    return _timed(run, seconds)


def _interleaved(fns, seconds, min_rounds=5):
    """Fastest seconds per call of each of ``fns``, called in turn (one round = one call of each) so
    that load on a shared machine hits them alike; the fastest round is the least disturbed one."""
    for fn in fns:
        fn()  # warm-up
    times = [[] for _ in fns]
    t_end = time.perf_counter() + seconds
    while time.perf_counter() < t_end or len(times[0]) < min_rounds:
        for fn, ts in zip(fns, times):
            t0 = time.perf_counter()
            fn()
            ts.append(time.perf_counter() - t0)
    return [min(ts) for ts in times]


def bench_check_cost(cls, kwargs, E, seconds, mode="step", block=10):
    """Microseconds per env step with the finite-action check on and off (``check_finite``): two envs
    that differ only in the switch, ``block`` steps of each in turn (``mode="step"``: the ``_step``
    loop of (c); ``"rollout"``: ``env.rollout``), fastest block of each."""
    def make(flag):
        env = cls([E], seed=0, **{**kwargs, "check_finite": flag})
        if mode == "rollout":
            return lambda: env.rollout(block, break_when_any_done=False)
        td0 = env.reset()
        actions = torch.stack([env.action_spec.rand() for _ in range(16)])

        def run():
            td = TensorDict({"observation": td0["observation"], "t": td0["t"]}, batch_size=[E])
            for i in range(block):
                td.set("action", actions[i % 16])
                out = env._step(td)
                td = TensorDict({"observation": out.get("observation"), "t": out.get("t")}, batch_size=[E])
        return run

    with torch.no_grad():
        on, off = _interleaved([make(True), make(False)], seconds)
    return on / block * 1e6, off / block * 1e6


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--envs", nargs="*", default=list(ENVS), choices=list(ENVS))
    p.add_argument("--sizes", nargs="*", type=int, default=[1, 64, 4096], help="rollout batch sizes")
    p.add_argument("--loop-size", type=int, default=4096, help="batch size of the _step loop")
    p.add_argument("--seconds", type=float, default=1.5, help="time per measurement")
    p.add_argument("--no-check-finite", action="store_true",
                   help="build the envs with check_finite=False for (a)-(c) (the check-cost lines measure both)")
    p.add_argument("--check-sizes", nargs="*", type=int, default=[1, 4096],
                   help="batch sizes of the check-cost measurement on the _step loop (none: skip it)")
    p.add_argument("--check-rollout-size", type=int, default=64,
                   help="batch size of the check-cost measurement on env.rollout (0: skip it)")
    p.add_argument("--threads", type=int, default=1,
                   help="torch intra-op threads (1: element-wise ops on a few thousand envs do not gain from "
                        "more, and on a shared 2-core machine extra threads make them many times slower)")
    args = p.parse_args(argv)
    torch.set_num_threads(args.threads)

    results = {}
    for name in args.envs:
        gym_id, kwargs = ENVS[name]
        cls = _env_cls(gym_id)
        kwargs = {**kwargs, "check_finite": not args.no_check_finite}
        r = {"gym_single": bench_gym(gym_id, kwargs, args.seconds)}
        for E in args.sizes:
            r[f"rollout_E{E}"] = bench_rollout(cls, kwargs, E, args.seconds)
        r[f"step_loop_E{args.loop_size}"] = bench_step_loop(cls, kwargs, args.loop_size, args.seconds)
        best = max(v for k, v in r.items() if k != "gym_single")
        r["best_batched"] = best
        r["ratio_best_to_gym"] = best / r["gym_single"]
        checks = [("step", E) for E in args.check_sizes]
        checks += [("rollout", args.check_rollout_size)] if args.check_rollout_size else []
        for mode, E in checks:
            on, off = bench_check_cost(cls, kwargs, E, args.seconds, mode)
            tag = f"{mode}_E{E}"
            r[f"check_us_{tag}"], r[f"check_cost_{tag}"] = on - off, on / off
        results[name] = {k: round(v, 3 if k.startswith("check_") else 1) for k, v in r.items()}
        print(f"{name:14s} " + "  ".join(f"{k}={v:,.3f}" if k.startswith("check_cost") else
                                         f"{k}={v:,.1f}" if k.startswith("check_us") else f"{k}={v:,.0f}"
                                         for k, v in results[name].items()), flush=True)
    print(json.dumps(results))
    return results


if __name__ == "__main__":
    main()
