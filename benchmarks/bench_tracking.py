"""Lock-on tracking in virtual time: one hour of 20 Hz tracking, how fast it simulates.

Run: .venv/bin/python benchmarks/bench_tracking.py [--hours 1] [--rate 20] [--repeats 5]

The instrument is the plt300 preset with survey noise; the prism circles it at 50 m, 0.05 rad/s
(vectorised trajectory). Reported, median wall time over repeats (one core, numpy on one thread):
- ``track`` end to end (aiming every tick, the servo loop, the readings with noise, the points);
- in the same run, the batched aiming of the same ticks alone (the vectorised part of the run:
  the floor a pure-numpy simulation could not go below) and the servo loop alone;
- the ratio of simulated time to wall time (the goal: >= 1800x real time, 1 h in < 2 s);
- with a trajectory that only takes one time per call (a scalar Python function), the same run.
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import math  # noqa: E402
import platform  # noqa: E402

import numpy as np  # noqa: E402

import rtsceres  # noqa: E402
from rtsceres.motion.axis_dynamics import AxisDynamics  # noqa: E402
from rtsceres.motion.tracking import LockOn, LockOnServo, track  # noqa: E402
from timing import cpu_description, median_time  # noqa: E402

RADIUS, RATE = 50.0, 0.05


def circling(t):
    a = 0.3 + RATE * np.asarray(t, dtype=float)
    return np.stack([RADIUS * np.sin(a), RADIUS * np.cos(a), np.full_like(a, 1.5)], axis=-1)


def circling_scalar(t):
    a = 0.3 + RATE * t
    return np.array([RADIUS * math.sin(a), RADIUS * math.cos(a), 1.5])


def driver(trajectory):
    scene = rtsceres.Scene()
    scene.add("prism", trajectory)
    return rtsceres.VirtualRTS.preset("plt300", scene=scene, noise="survey")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--hours", type=float, default=1.0)
    ap.add_argument("--rate", type=float, default=20.0)
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    duration = 3600.0 * args.hours
    print(f"machine: {cpu_description()}, {os.cpu_count()} cores, "
          f"Python {platform.python_version()}, numpy {np.__version__}")
    print(f"{args.hours:g} h of {args.rate:g} Hz tracking = {int(duration * args.rate)} samples, "
          f"median of {args.repeats}")

    full = median_time(lambda: track(driver(circling), "prism", duration, args.rate), args.repeats)
    drv = driver(circling)
    ticks = np.arange(int(duration * args.rate)) / args.rate
    xyz = circling(ticks)
    aim = median_time(lambda: drv._aim(xyz, 1), args.repeats)
    phi, theta, _ = drv._aim(xyz, 1)
    phi, theta = np.unwrap(phi).tolist(), np.unwrap(theta).tolist()
    sines = np.sin(theta).tolist()
    dyn = AxisDynamics.typical()
    lock = LockOn(servo_rate=args.rate)
    loop = median_time(lambda: LockOnServo(lock, lock.max_speed, dyn.max_acceleration, phi[0], theta[0]).run(
        phi, theta, sines), args.repeats)
    scalar = median_time(lambda: track(driver(circling_scalar), "prism", duration, args.rate), max(1, args.repeats // 2))
    print(f"{'what':<44}{'median [s]':>12}{'x real time':>14}{'/ aiming':>10}")
    for name, t in (("track (vectorised trajectory)", full), ("  batched aiming of every tick (baseline)", aim),
                    ("  servo loop alone", loop), ("track (scalar trajectory, one call per tick)", scalar)):
        print(f"{name:<44}{t:>12.3f}{duration / t:>14.0f}{t / aim:>10.1f}")


if __name__ == "__main__":
    main()
