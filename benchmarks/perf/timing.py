"""Per-call timing the micro-benchmarks share: warm up, then the median over `repeats` blocks of `calls` calls."""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable


def median_per_call_s(fn: Callable[[], object], calls: int, repeats: int, warmup: int = 1) -> float:
    """Seconds per call of `fn`: `warmup` untimed calls, then the median over `repeats` timed blocks."""
    for _ in range(warmup):
        fn()
    blocks = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(calls):
            fn()
        blocks.append((time.perf_counter() - t0) / calls)
    return statistics.median(blocks)
