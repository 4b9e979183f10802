"""The GPU check: ``python -m bench.device`` (a benchmark, not a test; docs/device.md).

Runs each of these on ``cpu`` and, where torch sees CUDA, on ``cuda`` in the same process:

* **envs**: every thesis env's ``_step`` loop (as ``bench.envs`` measures it) at E = 4096..65536;
* **graph**: the thesis Fig. 4.1 ship-steering graph + env, driven as a collector drives it (as
  ``bench.graph`` measures it), at E = 4096..65536;
* **ship_small**: the ship-small HCGL experiment (``+exp=ship_steering_small``) with R = 100 runs, a
  few epochs, through ``hcgl_torchrl.train.run`` (``device=`` as the config key);
* **prey_predator**: one epoch of ``+exp=prey_predator`` (DQN at the high level);
* **sac**: the loss learner's SAC on gymnasium Pendulum (``bench/sac_pendulum.py``), one epoch.

Prints one line per measurement, then ONE JSON line: per item the cpu and cuda figures (env steps
per second, wall seconds) and their ratio ``cuda / cpu`` (speed-up; > 1 means the GPU is faster),
``"cuda": "unavailable"`` where there is none (then only the cpu half runs).  ``--quick`` shrinks every
item to a smoke of about a minute on a CPU.  The full check is sized to finish in under 10 minutes
on one GPU machine (both halves together); ``--items`` runs a subset.
"""
from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

import torch
from tensordict import TensorDict

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

ITEMS = ("envs", "graph", "ship_small", "prey_predator", "sac")


def _sync(device: torch.device) -> None:
    if device.type == "cuda":
        torch.cuda.synchronize(device)


def _rate(fn, device, seconds: float, min_iters: int = 2) -> float:
    """``fn()`` returns env steps done; steps per second over at least ``seconds`` (after one warm-up)."""
    fn()
    _sync(device)
    steps, n, t0 = 0, 0, time.perf_counter()
    while n < min_iters or time.perf_counter() - t0 < seconds:
        steps += fn()
        n += 1
    _sync(device)
    return steps / (time.perf_counter() - t0)


def env_steps_per_s(name: str, E: int, device: torch.device, seconds: float, T: int) -> float:
    """``bench.envs``' ``_step`` loop (actions drawn once, state fed back) of env ``name`` on ``device``."""
    from bench.envs import ENVS, _env_cls

    gym_id, kwargs = ENVS[name]
    env = _env_cls(gym_id)([E], seed=0, device=device, check_finite=False, **kwargs)
    td0 = env.reset()
    actions = torch.stack([env.action_spec.rand() for _ in range(16)])

    def run():
        td = TensorDict({"observation": td0["observation"], "t": td0["t"]}, batch_size=[E], device=device)
        with torch.no_grad():
            for i in range(T):
                td.set("action", actions[i % 16])
                out = env._step(td)
                td = TensorDict({"observation": out.get("observation"), "t": out.get("t")}, batch_size=[E],
                                device=device)
        return E * T

    return _rate(run, device, seconds)


def graph_env_steps_per_s(E: int, device: torch.device, seconds: float, T: int) -> float:
    """``bench.graph``'s loop: Fig. 4.1's graph (fixed policies) + ship small, ``[1, E]``, on ``device``."""
    from envs import ShipSteeringEnv
    from hcgl_torchrl.experiments.ship_steering import FixedProportional, FixedSetPoint, ship_steering_graph

    env = ShipSteeringEnv([1, E], preset="small", seed=0, device=device, check_finite=False)
    pol = ship_steering_graph(FixedSetPoint(seed=0), FixedProportional()).compile(env=env).to(device)
    tenv = pol.wrap_env(env)
    state = {"td": tenv.reset()}

    def run():
        td = state["td"]
        with torch.no_grad():
            for _ in range(T):
                td = pol(td)
                _, td = tenv.step_and_maybe_reset(td)
        state["td"] = td
        return E * T

    return _rate(run, device, seconds)


def train_run(overrides: list[str], device: torch.device) -> dict:
    """``hcgl_torchrl.train.run`` of ``overrides`` with ``device=`` (and the env's finite-action check
    off, on both devices): its summary's wall and env steps/s."""
    from hydra import compose, initialize_config_dir

    from hcgl_torchrl.train import CONF_DIR, run

    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        cfg = compose(config_name="config", overrides=[*overrides, f"device={device}", "progress=false",
                                                       "+env.check_finite=false"])   # no per-step host sync
    with tempfile.TemporaryDirectory(prefix="hcgl_bench_device_") as d:
        t0 = time.perf_counter()
        s = run(cfg, Path(d) / "run")
        wall = time.perf_counter() - t0
    return {"wall_s": round(wall, 2), "env_steps_per_s": s["env_steps_per_s"], "J_mean": round(s["final"]["J_mean"], 3)}


def sac_run(device: torch.device, quick: bool) -> dict:
    from bench import sac_pendulum

    a = argparse.Namespace(hidden=[64, 64], alpha=0.1, lr=1e-3, batch_size=128, initial_size=200 if quick else 1000,
                           utd=0.5, epochs=1, train_episodes=1 if quick else 10, eval_episodes=1 if quick else 3,
                           quiet=True)
    r = sac_pendulum.run(4, 0, a, device=str(device))
    return {"wall_s": round(r["wall_s"], 2), "env_steps_per_s": round(r["env_steps_total"] / r["wall_s"], 1)}


def measure(item: str, device: torch.device, a) -> dict:
    """``{label: {"env_steps_per_s": ..., "wall_s": ...}}`` of one item on ``device``."""
    out = {}
    if item == "envs":
        from bench.envs import ENVS

        for name in ENVS:
            for E in a.sizes:
                t0 = time.perf_counter()
                r = env_steps_per_s(name, E, device, a.seconds, a.steps)
                out[f"{name}/E{E}"] = {"env_steps_per_s": round(r, 1), "wall_s": round(time.perf_counter() - t0, 2)}
    elif item == "graph":
        for E in a.sizes:
            t0 = time.perf_counter()
            r = graph_env_steps_per_s(E, device, a.seconds, a.steps)
            out[f"fig4.1/E{E}"] = {"env_steps_per_s": round(r, 1), "wall_s": round(time.perf_counter() - t0, 2)}
    elif item == "ship_small":
        q = ["runs=2", "envs_per_run=4", "trainer.epochs=1", "trainer.train_episodes=4", "trainer.eval_episodes=4"]
        out["quick" if a.quick else f"R100_epochs{a.ship_epochs}"] = train_run(
            ["+exp=ship_steering_small", *(q if a.quick else ["runs=100", f"trainer.epochs={a.ship_epochs}"])], device)
    elif item == "prey_predator":
        q = ["envs_per_run=8", "trainer.train_episodes=8", "trainer.eval_episodes=4", "+env.horizon=100"]
        out["quick" if a.quick else "epoch1"] = train_run(
            ["+exp=prey_predator", "trainer.epochs=1", f"threads={a.threads}", *(q if a.quick else [])], device)
    elif item == "sac":
        out["pendulum_R4"] = sac_run(device, a.quick)
    for k, v in out.items():
        print(f"{device}  {item:13s} {k:24s} {v}", flush=True)
    return out


def ratios(cpu: dict, cuda: dict) -> dict:
    """Per label: ``cuda / cpu`` of env steps per second (speed-up) and ``cpu / cuda`` of wall."""
    out = {}
    for k, c in cpu.items():
        g = cuda.get(k)
        if g:
            out[k] = {"speedup_env_steps": round(g["env_steps_per_s"] / max(c["env_steps_per_s"], 1e-9), 3),
                      "speedup_wall": round(c["wall_s"] / max(g["wall_s"], 1e-9), 3)}
    return out


def main(argv=None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--quick", action="store_true", help="a smoke of every item (about a minute on a CPU)")
    p.add_argument("--items", nargs="*", choices=ITEMS, default=list(ITEMS))
    p.add_argument("--sizes", nargs="*", type=int, default=None, help="E of envs and graph (default 4096 16384 65536)")
    p.add_argument("--steps", type=int, default=None, help="steps per timed call (default 100, --quick 10)")
    p.add_argument("--seconds", type=float, default=None, help="least seconds per measurement (default 2, --quick 0.2)")
    p.add_argument("--ship-epochs", type=int, default=2, help="epochs of the R = 100 ship-small run")
    p.add_argument("--threads", type=int, default=1, help="torch intra-op threads of the cpu half")
    a = p.parse_args(argv)
    a.sizes = a.sizes or ([1024] if a.quick else [4096, 16384, 65536])
    a.steps = a.steps or (10 if a.quick else 100)
    a.seconds = a.seconds if a.seconds is not None else (0.2 if a.quick else 2.0)
    if any(e < 1 for e in a.sizes) or a.steps < 1 or a.seconds < 0 or a.ship_epochs < 1 or a.threads < 1:
        p.error("--sizes, --steps, --ship-epochs and --threads must be positive, --seconds >= 0")
    torch.set_num_threads(a.threads)
    has_cuda = torch.cuda.is_available()
    devices = [torch.device("cpu")] + ([torch.device("cuda")] if has_cuda else [])
    res = {"cuda": torch.cuda.get_device_name(0) if has_cuda else "unavailable", "torch": torch.__version__,
           "quick": a.quick, "threads_cpu": a.threads, "items": {}}
    t0 = time.perf_counter()
    for item in a.items:
        got = {str(d): measure(item, d, a) for d in devices}
        entry = {"cpu": got["cpu"]}
        if has_cuda:
            entry["cuda"] = got["cuda"]
            entry["ratio_cuda_over_cpu"] = ratios(got["cpu"], got["cuda"])
        res["items"][item] = entry
    res["total_wall_s"] = round(time.perf_counter() - t0, 1)
    print(json.dumps(res))
    return res


if __name__ == "__main__":
    main()
