"""DQN update throughput: ``python -m bench.value`` (a benchmark, not a test).

Gradient updates per second of the prey-predator high-level network (thesis §4.3.3: 4 -> 300 ->
300 -> 9 ReLU, batch 500, RMSprop lr 1e-3, smooth-L1, hard target copy every 200 steps, SMDP
``gamma^N`` targets), one thread:

* ``r1_plain_torch``: a plain PyTorch loop (``nn.Sequential``, index sampling from tensors);
* ``r1``: :class:`~hcgl_torchrl.value.DQNLearner` with ``R = 1`` (TorchRL ``DQNLoss``, per-run
  ``TensorDictReplayBuffer``, ``HardUpdate``) doing the same update;
* ``r25``: one learner with ``R = 25`` (stacked parameters, batched matmuls), updates summed over runs;
* ``r25_sequential``: 25 single-run learners updated one after the other;
* ``r25_vmap_net`` / ``r25_bmm_net``: forward+backward passes per second (summed over runs) of the
  stacked network written with ``torch.func.stack_module_state`` + ``vmap(functional_call)`` vs
  the explicit batched matmuls of :class:`~hcgl_torchrl.value.StackedMLP`.

Each figure is the best of ``--repeats`` interleaved rounds (the least disturbed by other jobs).  Last line:
one JSON object, with the two target ratios ``r1_ratio`` (>= 0.8 wanted) and ``r25_speedup``
(>= 1.5 wanted), both from wall-clock rates, plus ``cpu_r1_ratio`` / ``cpu_r25_speedup``: the same
ratios from updates per CPU second of this process (less sensitive to other jobs on the cores).

Process settings, the same for every case since they are process-wide: ``THP_MEM_ALLOC_ENABLE=1``
(PyTorch's allocator gives tensors >= 2 MB transparent huge pages; ``--no-thp`` leaves it unset) and
the glibc setting :func:`hcgl_torchrl.value.memory.keep_freed_memory` that building a ``DQNLearner``
applies (``HCGL_KEEP_FREED_MEMORY=0`` turns it off).  The plain loop is plain eager PyTorch with the
optimiser's defaults.
"""
from __future__ import annotations

import argparse
import copy
import json
import os
import sys
import time

if "--no-thp" not in sys.argv:
    # PyTorch's CPU allocator: transparent huge pages for tensors >= 2 MB (read once, at the first such
    # allocation, so it must be set before torch allocates).  Process-wide: every case below gets it.
    os.environ.setdefault("THP_MEM_ALLOC_ENABLE", "1")

import torch
import torch.nn.functional as F
from tensordict import TensorDict
from torch import nn

from hcgl_torchrl.value import DQNLearner, StackedMLP

IN, OUT, HIDDEN, BATCH, GAMMA, TARGET_EVERY = 4, 9, (300, 300), 500, 0.99, 200


def fake_transitions(n: int, run: int, gen: torch.Generator) -> TensorDict:
    """Replay rows (the learner's buffer format) of one run."""
    return TensorDict({
        "observation": torch.rand(n, IN, generator=gen) * 10 - 5,
        "action": torch.randint(0, OUT, (n,), generator=gen),
        "run": torch.full((n,), run, dtype=torch.long),
        "steps_to_next_obs": torch.randint(1, 11, (n, 1), generator=gen).float(),
        "next": {"observation": torch.rand(n, IN, generator=gen) * 10 - 5,
                 "reward": -torch.rand(n, 1, generator=gen) * 5,
                 "terminated": torch.rand(n, 1, generator=gen) < 0.02,
                 "done": torch.rand(n, 1, generator=gen) < 0.05}}, [n])


def learner(R: int, fill: int, seed: int = 0, qnet=None) -> DQNLearner:
    L = DQNLearner(IN, OUT, n_runs=R, hidden=HIDDEN, lr=1e-3, optimizer="rmsprop", loss_function="smooth_l1",
                   batch_size=BATCH, initial_size=BATCH, max_size=fill, target_update=TARGET_EVERY, seed=seed,
                   qnet=qnet)
    g = torch.Generator().manual_seed(seed)
    L.buffer.extend(torch.cat([fake_transitions(fill, r, g) for r in range(R)]))
    return L


class PlainDQN:
    """The same update in plain PyTorch."""

    def __init__(self, fill: int, seed: int = 0):
        torch.manual_seed(seed)
        self.net = nn.Sequential(nn.Linear(IN, HIDDEN[0]), nn.ReLU(), nn.Linear(HIDDEN[0], HIDDEN[1]), nn.ReLU(),
                                 nn.Linear(HIDDEN[1], OUT))
        self.target = copy.deepcopy(self.net).requires_grad_(False)
        self.opt = torch.optim.RMSprop(self.net.parameters(), lr=1e-3)
        self.gen = torch.Generator().manual_seed(seed)
        d = fake_transitions(fill, 0, self.gen)
        self.x, self.a, self.n = d["observation"], d["action"], d["steps_to_next_obs"][:, 0]
        self.x2, self.r, self.term = d["next", "observation"], d["next", "reward"][:, 0], d["next", "terminated"][:, 0]
        self.steps = 0

    def update(self, k: int = 1):
        for _ in range(k):
            i = torch.randint(0, self.x.shape[0], (BATCH,), generator=self.gen)
            with torch.no_grad():
                y = self.r[i] + GAMMA ** self.n[i] * (~self.term[i]) * self.target(self.x2[i]).max(-1).values
            q = self.net(self.x[i]).gather(-1, self.a[i].unsqueeze(-1)).squeeze(-1)
            loss = F.smooth_l1_loss(q, y)
            self.opt.zero_grad(set_to_none=True)
            loss.backward()
            self.opt.step()
            self.steps += 1
            if self.steps % TARGET_EVERY == 0:
                self.target.load_state_dict(self.net.state_dict())


def rate(fn, updates_per_call: int, seconds: float) -> tuple[float, float]:
    """(updates per wall-clock second, updates per CPU second of this process) over ``seconds``."""
    fn()  # warm-up
    n, t0, c0 = 0, time.perf_counter(), time.process_time()
    while True:
        fn()
        n += 1
        dt = time.perf_counter() - t0
        if dt >= seconds and n >= 2:
            return n * updates_per_call / dt, n * updates_per_call / max(time.process_time() - c0, 1e-9)


def net_passes(R: int, kind: str):
    """Forward+backward of R stacked networks on [R, 500, 4]."""
    x = torch.randn(R, BATCH, IN)
    if kind == "bmm":
        net = StackedMLP(R, IN, OUT, HIDDEN)
        return lambda: net(x).sum().backward()
    from torch.func import functional_call, stack_module_state
    nets = [nn.Sequential(nn.Linear(IN, 300), nn.ReLU(), nn.Linear(300, 300), nn.ReLU(), nn.Linear(300, OUT))
            for _ in range(R)]
    params, buffers = stack_module_state(nets)
    base = copy.deepcopy(nets[0]).to("meta")
    f = torch.vmap(lambda p, b, xi: functional_call(base, (p, b), (xi,)))
    return lambda: f(params, buffers, x).sum().backward()


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=1.0, help="time per measurement")
    ap.add_argument("--repeats", type=int, default=8, help="interleaved rounds (best kept)")
    ap.add_argument("--fill", type=int, default=20_000, help="transitions per run in the replay buffers")
    ap.add_argument("--threads", type=int, default=1, help="torch intra-op threads (1: the shared-machine rule)")
    ap.add_argument("--no-thp", action="store_true", help="leave THP_MEM_ALLOC_ENABLE unset (4 KB pages)")
    args = ap.parse_args(argv)
    torch.set_num_threads(args.threads)
    R = 25
    plain = PlainDQN(args.fill)
    one = learner(1, args.fill, qnet=StackedMLP.from_sequentials([plain.net]))   # same initial weights
    many = learner(R, args.fill)
    seq = [learner(1, args.fill, seed=s) for s in range(R)]
    nets = {k: net_passes(R, k) for k in ("bmm", "vmap")}
    cases = {
        "r1_plain_torch_updates_per_s": (lambda: plain.update(5), 5),
        "r1_updates_per_s": (lambda: one.update(5), 5),
        "r25_updates_per_s_total": (lambda: many.update(1), R),
        "r25_sequential_updates_per_s_total": (lambda: [L.update(1) for L in seq], R),
        "r25_bmm_net_passes_per_s_total": (nets["bmm"], R),
        "r25_vmap_net_passes_per_s_total": (nets["vmap"], R),
    }
    best = {k: 0.0 for k in cases}
    best_cpu = {k: 0.0 for k in cases}
    for rep in range(args.repeats):
        for k, (fn, per) in cases.items():
            wall, cpu = rate(fn, per, args.seconds)
            best[k], best_cpu[k] = max(best[k], wall), max(best_cpu[k], cpu)
        print(f"round {rep + 1}: " + ", ".join(f"{k}={v:.1f}" for k, v in best.items()), flush=True)
    out = {k: round(v, 2) for k, v in best.items()}
    out["r1_ratio"] = round(best["r1_updates_per_s"] / best["r1_plain_torch_updates_per_s"], 3)
    out["r25_speedup"] = round(best["r25_updates_per_s_total"] / best["r25_sequential_updates_per_s_total"], 3)
    # the same ratios per CPU second of this process (less sensitive to other processes taking the cores)
    out["cpu_r1_ratio"] = round(best_cpu["r1_updates_per_s"] / best_cpu["r1_plain_torch_updates_per_s"], 3)
    out["cpu_r25_speedup"] = round(best_cpu["r25_updates_per_s_total"] / best_cpu["r25_sequential_updates_per_s_total"], 3)
    out.update(threads=torch.get_num_threads(), thp=os.environ.get("THP_MEM_ALLOC_ENABLE", "0"),
               network="4-300-300-9 ReLU", batch=BATCH, runs=R)
    print(json.dumps(out))
    return out


if __name__ == "__main__":
    main()
