"""The timing helper the benchmarks share (imported from the script's own directory)."""

import statistics
import time


def median_time(fn, repeats: int) -> float:
    """Median wall time (s) of `repeats` calls of `fn` (the median resists a shared machine's spikes)."""
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)
