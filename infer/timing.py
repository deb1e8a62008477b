"""One way to time things: median over repeats after warm-up calls."""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable


def calls_per_second(fn: Callable[[], object], repeats: int = 20, warmup: int = 3) -> float:
    """Calls of ``fn`` per second: the median of ``repeats`` timed calls after ``warmup`` calls.

    A traced TorchScript graph runs its first two calls slowly (trace, then profile and
    optimise): with one warm-up, fish seq's 61 FPS at batch 1 in an eval was 115-130 steady."""
    for _ in range(warmup):
        fn()
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return 1.0 / statistics.median(times)
