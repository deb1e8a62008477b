"""One way to time things: median over repeats after a warm-up call."""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable


def calls_per_second(fn: Callable[[], object], repeats: int = 20) -> float:
    """Calls of ``fn`` per second: the median of ``repeats`` timed calls after one warm-up."""
    fn()
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return 1.0 / statistics.median(times)
