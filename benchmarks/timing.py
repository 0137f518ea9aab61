"""The helpers the benchmarks share: timing and the processor's name (imported from the script's own directory)."""

import platform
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


def cpu_description() -> str:
    """The processor as the tables must name it: /proc/cpuinfo's model name, which a VM may shorten
    to the vendor's family name alone ("AMD EPYC" for Zen 1 and Zen 3 alike, two to three times
    apart in these benchmarks), so also its family and model numbers and the vector extensions
    the kernels choose between (AVX2, AVX-512)."""
    fields = {}
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                key, _, value = line.partition(":")
                if not line.strip():
                    break  # the first processor's block
                fields.setdefault(key.strip(), value.strip())
    except OSError:
        return platform.processor() or platform.machine()
    name = fields.get("model name", platform.processor() or platform.machine())
    flags = set(fields.get("flags", "").split())
    isa = [label for flag, label in (("avx2", "AVX2"), ("fma", "FMA"), ("avx512f", "AVX-512")) if flag in flags]
    return f"{name} (family {fields.get('cpu family', '?')}, model {fields.get('model', '?')}; {', '.join(isa) or 'no AVX2'})"
