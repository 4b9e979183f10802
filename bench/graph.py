"""Control-graph throughput: ``python -m bench.graph`` (a benchmark, not a test).

Control cycles of the thesis Fig. 4.1 ship-steering graph (fixed-parameter policies, no learning)
together with the batched ship-steering env (small preset, one run: [1, E]), driven like a TorchRL collector
(``policy(td)`` then ``env.step_and_maybe_reset``), at E = 1, 64, 1024, 4096; eager, and with
``torch.compile`` of the graph when ``--compile`` is given and it works on this CPU.  Also the cost
of each block at the largest E.

``--ratio-size E`` (default 4096): in the same run, blocks of whole control cycles (graph + the
graph's env, lean ``step_and_maybe_reset``), of the same cycles on TorchRL's generic
``step_and_maybe_reset`` (``wrap_env(lean=False)``), and of the env's bare ``_step`` loop (as
``python -m bench.envs`` figure (c): actions drawn once, state fed back) are timed in turn (A, B, C,
A, B, C, ...), and the fastest block of each gives ``cycle_over_step`` (whole cycle / bare step) and
``generic_over_lean``.  Last line: one JSON object.
"""
from __future__ import annotations

import argparse
import json
import time

import torch
from tensordict import TensorDict

from envs import ShipSteeringEnv
from hcgl_torchrl.experiments.ship_steering import FixedProportional, FixedSetPoint, ship_steering_graph


def build(E, seed=0, lean=True):
    env = ShipSteeringEnv([1, E], preset="small", seed=seed)   # [R, E]: the env as the graph runs it
    pol = ship_steering_graph(FixedSetPoint(seed=seed), FixedProportional()).compile(env=env)
    return pol, pol.wrap_env(env, lean=lean)


def _cycle_block(E, lean, steps):
    """A function running ``steps`` control cycles (carrying the tensordict over between calls)."""
    pol, tenv = build(E, lean=lean)
    state = {"td": tenv.reset()}

    def run():
        td = state["td"]
        with torch.no_grad():
            for _ in range(steps):
                td = pol(td)
                _, td = tenv.step_and_maybe_reset(td)
        state["td"] = td
    return run


def _bare_step_block(E, steps):
    """``steps`` calls of the env's bare ``_step`` (bench.envs figure (c)): 16 actions drawn once, the
    state fed back, no TorchRL machinery."""
    env = ShipSteeringEnv([1, E], preset="small", seed=0)
    td0 = env.reset()
    actions = torch.stack([env.action_spec.rand() for _ in range(16)])

    def run():
        td = TensorDict({"observation": td0["observation"], "t": td0["t"]}, batch_size=env.batch_size)
        with torch.no_grad():
            for i in range(steps):
                td.set("action", actions[i % 16])
                out = env._step(td)
                td = TensorDict({"observation": out.get("observation"), "t": out.get("t")},
                                batch_size=env.batch_size)
    return run


def cycle_over_step(E, steps=50, rounds=8):
    """Microseconds per lean cycle, per generic cycle and per bare ``_step`` at ``[1, E]``, timed in
    alternating blocks (fastest block of each), and their ratios."""
    fns = {"lean_cycle": _cycle_block(E, True, steps), "generic_cycle": _cycle_block(E, False, steps),
           "bare_step": _bare_step_block(E, steps)}
    times = {k: [] for k in fns}
    for fn in fns.values():
        fn()  # warm-up
    for _ in range(rounds):
        for k, fn in fns.items():
            t0 = time.perf_counter()
            fn()
            times[k].append((time.perf_counter() - t0) / steps * 1e6)
    us = {f"{k}_us": round(min(v), 1) for k, v in times.items()}
    return {"E": E, **us, "cycle_over_step": round(us["lean_cycle_us"] / us["bare_step_us"], 2),
            "generic_over_step": round(us["generic_cycle_us"] / us["bare_step_us"], 2),
            "generic_over_lean": round(us["generic_cycle_us"] / us["lean_cycle_us"], 2)}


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
    p.add_argument("--ratio-size", type=int, default=4096,
                   help="E of the same-run comparison whole cycle / bare env _step (0: skip it)")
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
    if args.ratio_size:
        res["cycle_vs_step"] = r = cycle_over_step(args.ratio_size)
        print(f"E={r['E']}: lean cycle {r['lean_cycle_us']:.0f} us, generic cycle {r['generic_cycle_us']:.0f} us, "
              f"bare _step {r['bare_step_us']:.0f} us: cycle_over_step {r['cycle_over_step']:.2f} "
              f"(generic {r['generic_over_step']:.2f}), generic_over_lean {r['generic_over_lean']:.2f}", flush=True)
    print(json.dumps(res))
    return res


if __name__ == "__main__":
    main()
