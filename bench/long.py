"""Epoch cost of the long experiments: ``python -m bench.long [--which a,b] [--batches N]`` (a benchmark,
not a test).

Times a fixed amount of each long experiment's training with its documented config (the same work
on every checkout, so two checkouts compare by the ratio of their times): the agent and env of
``python train.py +exp=<exp>`` at its defaults (runs, envs per run, ``steps_per_batch``, threads 1),
driven as in a training phase (a TorchRL ``Collector`` over the wrapped env, ``agent.learn`` on
every batch, synchronous waves where the experiment uses them), ``--warm`` untimed batches first
(prey-predator: past C_H's replay warm-up, so that its DQN updates are inside the timed part),
then ``--batches`` timed batches.  A whole epoch (35-150 s each) is too long to alternate on shared
cores; the batches are a slice of one with the epoch's per-step shape.

Each experiment runs in a process of its own (a learner's process-wide allocator setting,
:mod:`hcgl_torchrl.value.memory`, would otherwise carry over into the next experiment).  Per
experiment it prints the timed seconds, ms per batch, env steps per second and a ``digest``:
the sum of the collected rewards and of every learner parameter after the last batch, so that two
checkouts that should compute the same thing can be seen to (the same seed, the same digest).
Last line: one JSON object.

Before/after comparisons: run it on each checkout alternately (A, B, A, B) and take ratios
(docs/speed.md, "Long experiments").
"""
from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

import torch

#: experiment -> (exp overrides, untimed warm batches, timed batches)
EXPERIMENTS = {
    "prey_predator": (["+exp=prey_predator"], 25, 20),
    "ship_big": (["+exp=ship_steering_big"], 2, 8),
    "ghavamzadeh": (["+exp=ship_steering_big_ghavamzadeh"], 2, 8),
    "segway": (["+exp=segway"], 1, 10),
}


def _compose(overrides: list[str]):
    from hydra import compose, initialize_config_dir

    from hcgl_torchrl.train import CONF_DIR

    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        return compose(config_name="config", overrides=[*overrides, "threads=1", "progress=false"])


def _digest(agent, reward_sum: float) -> float:
    """Collected rewards plus every parameter and buffer of the agent: equal on two checkouts that
    compute the same thing."""
    s = reward_sum
    with torch.no_grad():
        for t in list(agent.parameters()) + list(agent.buffers()):
            if t.is_floating_point():
                s += float(t.double().sum())
    return s


def run_one(name: str, warm: int | None = None, batches: int | None = None, seed: int = 0) -> dict:
    """Time ``batches`` collector batches (after ``warm`` untimed ones) of experiment ``name``."""
    from torchrl.collectors import Collector

    from hcgl_torchrl.runtime.trainer import Trainer
    from hcgl_torchrl.train import build, check_config

    if name not in EXPERIMENTS:
        raise ValueError(f"bench.long: unknown experiment {name!r}; choose from {sorted(EXPERIMENTS)}")
    overrides, w0, b0 = EXPERIMENTS[name]
    warm = w0 if warm is None else warm
    batches = b0 if batches is None else batches
    cfg = _compose([*overrides, f"seed={seed}"])
    check_config(cfg)
    torch.manual_seed(seed)
    env, agent = build(cfg)
    tr = cfg.trainer
    trainer = Trainer(env, agent, train_episodes=tr.train_episodes, eval_episodes=tr.eval_episodes,
                      steps_per_batch=tr.steps_per_batch, synchronous=tr.synchronous)
    tenv, T = trainer.tenv, trainer.T
    agent.train(True)
    agent.reset_induced()
    if trainer.waves is not None:
        trainer.waves.start(T, quota=-(-tr.train_episodes // trainer.E))
    collector = Collector(tenv, agent, frames_per_batch=trainer.R * trainer.E * T, total_frames=-1,
                          auto_register_policy_transforms=False, device=tenv.device)
    rewards, steps = 0.0, 0
    # the clock runs from the end of the last warm batch (collection of the next one included)
    t0, c0 = time.perf_counter(), time.process_time()
    try:
        for i, batch in enumerate(collector):
            agent.learn(batch)
            if i >= warm:
                steps += batch.numel()
                rewards += float(batch.get(("next", "reward")).double().sum())
            if i + 1 == warm:
                t0, c0 = time.perf_counter(), time.process_time()
            if i + 1 >= warm + batches:
                break
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    finally:
        collector.shutdown()
        if trainer.waves is not None:
            trainer.waves.stop()
    return {"wall_s": round(wall, 3), "cpu_s": round(cpu, 3), "ms_per_batch": round(1e3 * wall / batches, 1),
            "env_steps_per_s": round(steps / wall), "R": trainer.R, "E": trainer.E, "T": T, "warm": warm,
            "batches": batches, "digest": _digest(agent, rewards)}


def _in_own_process(name: str, a) -> dict:
    """``run_one(name, ...)`` in a fresh interpreter (``python -m bench.long --which name``)."""
    cmd = [sys.executable, "-m", "bench.long", "--which", name, "--seed", str(a.seed)]
    for flag, v in (("--batches", a.batches), ("--warm", a.warm)):
        if v is not None:
            cmd += [flag, str(v)]
    out = subprocess.run(cmd, capture_output=True, text=True, cwd=Path(__file__).resolve().parents[1])
    if out.returncode != 0:
        raise RuntimeError(f"bench.long: {name} failed:\n{out.stderr[-2000:]}")
    return json.loads(out.stdout.strip().splitlines()[-1])[name]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--which", default=",".join(EXPERIMENTS),
                    help=f"comma-separated experiments (default all): {','.join(EXPERIMENTS)}")
    ap.add_argument("--batches", type=int, default=None, help="timed batches (default: per experiment)")
    ap.add_argument("--warm", type=int, default=None, help="untimed batches first (default: per experiment)")
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args(argv)
    names = [n for n in a.which.split(",") if n]
    unknown = [n for n in names if n not in EXPERIMENTS]
    if unknown:
        ap.error(f"--which: unknown {unknown}; choose from {','.join(EXPERIMENTS)}")
    for v, flag in ((a.batches, "--batches"), (a.warm, "--warm")):
        if v is not None and v < (1 if flag == "--batches" else 0):
            ap.error(f"{flag} must be >= {1 if flag == '--batches' else 0}, got {v}")
    torch.set_num_threads(1)
    out = {}
    for n in names:
        out[n] = run_one(n, a.warm, a.batches, a.seed) if len(names) == 1 else _in_own_process(n, a)
        print(f"{n}: {out[n]['wall_s']} s for {out[n]['batches']} batches ({out[n]['ms_per_batch']} ms/batch, "
              f"{out[n]['env_steps_per_s']} env steps/s), digest {out[n]['digest']!r}", flush=True)
    print(json.dumps(out))


if __name__ == "__main__":
    main()
