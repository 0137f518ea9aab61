"""The helpers the benchmarks share: timing and the processor's name (imported from the script's own directory)."""

import platform
import statistics
import time


def median_run(fn, repeats: int, cpu_clock=time.process_time):
    """((median wall time, median CPU time) in s, the last call's result) of `repeats` calls of `fn`.
    The median resists a shared machine's spikes; the CPU time (`cpu_clock`: the process's, or
    time.thread_time for work that stays in the calling thread) leaves out what other processes
    take."""
    walls, cpus, result = [], [], None
    for _ in range(repeats):
        w0, c0 = time.perf_counter(), cpu_clock()
        result = fn()
        cpus.append(cpu_clock() - c0)
        walls.append(time.perf_counter() - w0)
    return (statistics.median(walls), statistics.median(cpus)), result


def median_time(fn, repeats: int) -> float:
    """Median wall time (s) of `repeats` calls of `fn` (median_run's wall time alone)."""
    return median_run(fn, repeats)[0][0]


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
