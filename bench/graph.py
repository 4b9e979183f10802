"""Control-graph throughput: ``python -m bench.graph`` (a benchmark, not a test).

Control cycles of the thesis Fig. 4.1 ship-steering graph (fixed-parameter policies, no learning)
together with the batched ship-steering env (small preset, one run: [1, E]), driven like a TorchRL collector
(``policy(td)`` then ``env.step_and_maybe_reset``), at E = 1, 64, 1024, 4096; eager, and with
``torch.compile`` of the graph when ``--compile`` is given and it works on this CPU.  Also the cost
of each block at the largest E.  Last line: one JSON object.
"""
from __future__ import annotations

import argparse
import json
import time

import torch

from envs import ShipSteeringEnv
from hcgl_torchrl.experiments.ship_steering import FixedProportional, FixedSetPoint, ship_steering_graph


def build(E, seed=0):
    env = ShipSteeringEnv([1, E], preset="small", seed=seed)   # [R, E]: the env as the graph runs it
    pol = ship_steering_graph(FixedSetPoint(seed=seed), FixedProportional()).compile(env=env)
    return pol, pol.wrap_env(env)


def cycles_per_s(pol, tenv, steps, policy=None):
    policy = policy or pol
    td = tenv.reset()
    with torch.no_grad():
        for _ in range(3):
            td = policy(td)
            _, td = tenv.step_and_maybe_reset(td)
        t0 = time.perf_counter()
        for _ in range(steps):
            td = policy(td)
            _, td = tenv.step_and_maybe_reset(td)
        dt = time.perf_counter() - t0
    return steps / dt


def per_block_us(pol, tenv, reps=50):
    td = tenv.reset()
    with torch.no_grad():
        td = pol(td)
        out = {}
        for name, m in zip(pol.order, pol._blocks):
            t0 = time.perf_counter()
            for _ in range(reps):
                m.forward(td)
            out[name] = (time.perf_counter() - t0) / reps * 1e6
        t0 = time.perf_counter()
        for _ in range(reps):
            pol(td)
        out["graph_total"] = (time.perf_counter() - t0) / reps * 1e6
        t0 = time.perf_counter()
        for _ in range(reps):
            _, td2 = tenv.step_and_maybe_reset(td.clone(False))
        out["env_step_and_maybe_reset"] = (time.perf_counter() - t0) / reps * 1e6
    return out


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--sizes", nargs="*", type=int, default=[1, 64, 1024, 4096])
    p.add_argument("--steps", type=int, default=200)
    p.add_argument("--compile", action="store_true", help="also measure torch.compile(graph)")
    p.add_argument("--threads", type=int, default=1,
                   help="torch intra-op threads (1: element-wise ops on a few thousand envs do not gain from "
                        "more, and on a shared 2-core machine extra threads make them many times slower)")
    args = p.parse_args(argv)
    torch.set_num_threads(args.threads)
    res = {"eager": {}, "compiled": {}}
    for E in args.sizes:
        pol, tenv = build(E)
        c = cycles_per_s(pol, tenv, args.steps if E > 1 else args.steps * 2)
        res["eager"][f"E{E}"] = {"cycles_per_s": round(c, 1), "env_steps_per_s": round(c * E, 1)}
        print(f"eager    E={E:5d}: {c:9.1f} cycles/s  {c * E:12,.0f} env steps/s", flush=True)
    if args.compile:
        for E in args.sizes:
            pol, tenv = build(E)
            try:
                cpol = torch.compile(pol, dynamic=False)
                t0 = time.perf_counter()
                cycles_per_s(pol, tenv, 1, policy=cpol)
                compile_s = time.perf_counter() - t0
                c = cycles_per_s(pol, tenv, args.steps, policy=cpol)
                res["compiled"][f"E{E}"] = {"cycles_per_s": round(c, 1), "env_steps_per_s": round(c * E, 1),
                                            "compile_s": round(compile_s, 1)}
                print(f"compiled E={E:5d}: {c:9.1f} cycles/s  {c * E:12,.0f} env steps/s (compile {compile_s:.0f}s)",
                      flush=True)
            except Exception as err:  # noqa: BLE001 - report and go on
                res["compiled"][f"E{E}"] = {"error": f"{type(err).__name__}: {str(err)[:200]}"}
                print(f"compiled E={E}: failed: {type(err).__name__}: {str(err)[:200]}", flush=True)
    pol, tenv = build(max(args.sizes))
    res["per_block_us"] = {k: round(v, 1) for k, v in per_block_us(pol, tenv).items()}
    print("per block (us):", res["per_block_us"])
    print(json.dumps(res))
    return res


if __name__ == "__main__":
    main()
