"""Batched model calls with encoder and EDM errors against the same calls without them.

Run: .venv/bin/python benchmarks/bench_sensor_inverse.py [--n 1000000] [--repeats 7]

The model takes readings: with encoder errors every batched call first inverts the N x 2 control
readings to true angles (Newton, reading = psi + e(psi), sensor_corrections.hpp), with an EDM
error the N distances too. Contenders on the random 2-joint model of bench_fk.py and the same N
(phi, theta) pairs, per instruction-set variant (set_pose_kernel), median wall time of repeats:
- tool_pose without sensor errors: the baseline every ratio is taken against;
- tool_pose with encoder errors of a real instrument (eccentricity and graduation harmonics
  1, 2, 3, 7 of some arc-seconds), and the same with a high graduation harmonic (order 360);
- true_controls alone (the inversion itself);
- edm_point without sensor errors (a second baseline) and with encoder and EDM errors (scale
  and cyclic).
Goal: with encoder errors within 2-3x of the error-free tool_pose.
"""

from __future__ import annotations

import argparse
import os
import platform

import numpy as np

import rtsceres
from bench_fk import random_model
from timing import cpu_description, median_time

ARC_SECOND = np.pi / 648000


def encoders(orders) -> list:
    rng = np.random.default_rng(2)
    return [rtsceres.EncoderError([rtsceres.EncoderHarmonic.from_amplitude_phase(h, 2 * ARC_SECOND / h,
                                                                                 rng.uniform(0, 2 * np.pi))
                                   for h in orders]) for _ in range(2)]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--n", type=int, default=1_000_000)
    parser.add_argument("--repeats", type=int, default=7)
    args = parser.parse_args()

    plain = random_model()
    real = random_model()
    real.encoders = encoders((1, 2, 3, 7))
    high = random_model()
    high.encoders = encoders((1, 2, 360))
    edm = random_model()
    edm.encoders = real.encoders
    edm.edm = rtsceres.EdmError.from_amplitude_phase(scale_ppm=20.0, amplitude=5e-4, wavelength=1.5, phase=0.3)
    rng = np.random.default_rng(1)
    phi, theta = rng.uniform(0, 2 * np.pi, args.n), rng.uniform(0, np.pi, args.n)
    distance = rng.uniform(0.5, 200.0, args.n)

    print(f"machine: {cpu_description()}, {os.cpu_count()} cores; python {platform.python_version()}, numpy {np.__version__}")
    print(f"N = {args.n} poses, median of {args.repeats} repeats; kernels: "
          f"{', '.join(rtsceres.available_pose_kernels())} (automatic: {rtsceres.pose_kernel()})\n")

    try:
        for kernel in reversed(rtsceres.available_pose_kernels()):
            rtsceres.set_pose_kernel(kernel)
            base = median_time(lambda: plain.tool_pose("edm", phi, theta), args.repeats)
            edm_base = median_time(lambda: plain.edm_point(phi, theta, distance), args.repeats)
            rows = [("tool_pose, no sensor errors (baseline)", base, base),
                    ("tool_pose, encoder errors h = 1, 2, 3, 7",
                     median_time(lambda: real.tool_pose("edm", phi, theta), args.repeats), base),
                    ("tool_pose, encoder errors h = 1, 2, 360",
                     median_time(lambda: high.tool_pose("edm", phi, theta), args.repeats), base),
                    ("true_controls alone, h = 1, 2, 3, 7",
                     median_time(lambda: real.true_controls(phi, theta), args.repeats), base),
                    ("edm_point, no sensor errors (baseline 2)", edm_base, edm_base),
                    ("edm_point, encoder and EDM errors",
                     median_time(lambda: edm.edm_point(phi, theta, distance), args.repeats), edm_base)]
            print(f"[{kernel}]")
            print(f"{'call':44s} {'time [ms]':>10s} {'M/s':>8s} {'x baseline':>11s}")
            for name, t, reference in rows:
                print(f"{name:44s} {1e3 * t:10.1f} {args.n / t / 1e6:8.2f} {t / reference:11.2f}")
            print()
    finally:
        rtsceres.set_pose_kernel("auto")


if __name__ == "__main__":
    main()
