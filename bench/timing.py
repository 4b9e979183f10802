"""Timing helper shared by the benchmarks."""
from __future__ import annotations

import time


def best_of(fn, repeats: int) -> float:
    """The shortest of ``repeats`` wall-clock timings of ``fn()`` (seconds): the least disturbed by
    other jobs on a shared machine."""
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)
