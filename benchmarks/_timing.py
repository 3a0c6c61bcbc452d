"""Small timing helpers shared by the benchmarks (best of N after a warm-up call)."""

from __future__ import annotations

import time
from collections.abc import Callable


def best_time(fn: Callable[[], object], repeat: int = 3, warmup: bool = True) -> float:
    """Best wall time (s) of ``repeat`` calls, after one untimed call when ``warmup``."""
    if warmup:
        fn()
    best = float("inf")
    for _ in range(repeat):
        start = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - start)
    return best
