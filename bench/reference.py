"""The main job against the plain-PyTorch reference, side by side (docs/speed.md).

    python -m bench.reference --reference PATH/hcgl_batched.py --epochs 6 --pairs 2 [--out DIR] [--main-overrides K=V ...]

Runs, alternately and ``--pairs`` times, the main job

    python train.py +exp=ship_steering_small trainer.epochs=<epochs> hydra.run.dir=<out>/main_<i>

and the reference

    python <reference> --mode async --R 20 --epochs <epochs> --threads 1 --out <out>/reference_<i>.json

each as its own process with one thread (``OMP_NUM_THREADS=MKL_NUM_THREADS=1``; the main job's
``threads`` is 1 by default), so that load on a shared machine hits both alike.  The reference is a
separate script kept outside the repository (``hcgl_batched.py``, given with ``--reference``): a
measuring stick that is run, never imported.  Each pair prints the wall time, the
user CPU time and the peak resident memory of both processes and their ratios (main / reference),
with each side's final J and environment steps; the last line is one JSON object with every pair
and the median wall and CPU ratios.
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def reference_path(path: str | os.PathLike) -> Path:
    """The reference script ``path`` (a relative one from the repository root); a one-line error when
    it is not a file."""
    p = Path(path)
    p = p if p.is_absolute() else ROOT / p
    if not p.is_file():
        raise SystemExit(f"bench.reference: no reference script at {p}; pass --reference PATH to the plain-PyTorch "
                         f"hcgl_batched.py")
    return p.resolve()


def commands(epochs: int, reference: Path, out: Path, i: int, overrides=()) -> tuple[list[str], list[str]]:
    """The main job's and the reference's command lines of pair ``i``."""
    main = [sys.executable, "train.py", "+exp=ship_steering_small", f"trainer.epochs={epochs}",
            f"hydra.run.dir={out / f'main_{i}'}", "progress=false", *overrides]
    ref = [sys.executable, str(reference), "--mode", "async", "--R", "20", "--epochs", str(epochs),
           "--threads", "1", "--out", str(out / f"reference_{i}.json")]
    return main, ref


def timed(cmd: list[str], log: Path) -> dict:
    """Run ``cmd`` from the repository root with one thread; its wall seconds, user CPU seconds and peak
    resident MiB (the process's own rusage, from ``os.wait4``)."""
    env = {**os.environ, "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
    t0 = time.perf_counter()
    with open(log, "w") as f:
        proc = subprocess.Popen(cmd, cwd=ROOT, env=env, stdout=f, stderr=subprocess.STDOUT)
        _, status, usage = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - t0
    proc.returncode = os.waitstatus_to_exitcode(status)
    if proc.returncode != 0:
        tail = log.read_text().strip().splitlines()[-3:]
        raise SystemExit(f"bench.reference: {' '.join(cmd[:3])} ... exited with {proc.returncode}: "
                         f"{' | '.join(tail)} (log {log})")
    return {"wall_s": round(wall, 2), "user_s": round(usage.ru_utime, 2), "peak_mib": round(usage.ru_maxrss / 1024, 1)}


def main_result(run_dir: Path) -> dict:
    s = json.loads((run_dir / "summary.json").read_text())
    return {"J_final": round(s["final"]["J_mean"], 3), "env_steps": s["env_steps"]}


def reference_result(path: Path) -> dict:
    r = json.loads(path.read_text())
    return {"J_final": round(r["curve"][-1]["J_mean"], 3), "env_steps": r["counters"]["env_steps"],
            "slot_steps": r["counters"]["slot_steps"]}


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(prog="python -m bench.reference", description=__doc__.split("\n\n")[0])
    ap.add_argument("--epochs", type=int, default=6, help="epochs of both jobs (default 6)")
    ap.add_argument("--pairs", type=int, default=2, help="alternating (main, reference) pairs (default 2)")
    ap.add_argument("--reference", required=True,
                    help="the plain-PyTorch reference script hcgl_batched.py (a relative path is taken from the "
                         "repository root)")
    ap.add_argument("--out", default=None, help="folder of the runs' outputs and logs (default: a new one under /tmp)")
    ap.add_argument("--main-overrides", nargs="*", default=[], help="extra train.py overrides of the main job")
    args = ap.parse_args(argv)
    for name in ("epochs", "pairs"):
        if getattr(args, name) < 1:
            ap.error(f"--{name} must be a positive int, got {getattr(args, name)}")
    reference = reference_path(args.reference)
    out = Path(args.out) if args.out else Path(tempfile.mkdtemp(prefix="bench_reference_"))
    out.mkdir(parents=True, exist_ok=True)
    pairs = []
    for i in range(args.pairs):
        main_cmd, ref_cmd = commands(args.epochs, reference, out, i, args.main_overrides)
        m = {**timed(main_cmd, out / f"main_{i}.log"), **main_result(out / f"main_{i}")}
        r = {**timed(ref_cmd, out / f"reference_{i}.log"), **reference_result(out / f"reference_{i}.json")}
        pair = {"main": m, "reference": r, "wall_ratio": round(m["wall_s"] / r["wall_s"], 3),
                "user_ratio": round(m["user_s"] / r["user_s"], 3)}
        pairs.append(pair)
        print(f"pair {i}: main {m['wall_s']:.1f} s wall, {m['user_s']:.1f} s user, {m['peak_mib']:.0f} MiB, "
              f"J {m['J_final']}, {m['env_steps']:,} env steps | reference {r['wall_s']:.1f} s, {r['user_s']:.1f} s, "
              f"{r['peak_mib']:.0f} MiB, J {r['J_final']}, {r['env_steps']:,} env steps | "
              f"ratio wall {pair['wall_ratio']:.2f}, user {pair['user_ratio']:.2f}", flush=True)
    result = {"epochs": args.epochs, "pairs": pairs, "out": str(out),
              "median_wall_ratio": round(statistics.median(p["wall_ratio"] for p in pairs), 3),
              "median_user_ratio": round(statistics.median(p["user_ratio"] for p in pairs), 3),
              "main_command": " ".join(commands(args.epochs, reference, out, 0, args.main_overrides)[0][1:]),
              "reference_command": " ".join(commands(args.epochs, reference, out, 0)[1][1:])}
    print(json.dumps(result))
    return result


if __name__ == "__main__":
    main()
