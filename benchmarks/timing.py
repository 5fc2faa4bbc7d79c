"""The benchmarks' shared timer (run the scripts from anywhere: their folder is on sys.path)."""
from __future__ import annotations

import statistics
import time


def median_s(work, repeats: int, warm_up: bool = True) -> float:
    """Median wall time (s) of ``work()`` over ``repeats`` calls, after one untimed warm-up call."""
    if warm_up:
        work()
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        work()
        times.append(time.perf_counter() - start)
    return statistics.median(times)
