"""Batched aiming (inverse kinematics): targets/s for rtsceres and, in the same run, baselines.

Run: .venv/bin/python benchmarks/bench_aim.py [--n 1000000] [--repeats 5] [--scipy-subset 2000]

All contenders solve the same problem on the same random instrument (`VirtualRTS.random(0).truth`,
mm offsets and mrad axis errors) for the same N random targets (0.5 m to 2 km, zenith angle in
[0.05, pi - 0.05], face I):
- rtsceres ``KinematicModel.aim`` (C++, one thread: closed-form start + damped Newton to round-off);
- scipy.optimize.root (MINPACK hybrj, analytic Jacobian) per target on a subset, extrapolated
  to N: what one would write in Python without rtsceres;
- a vectorised numpy Newton over all N targets (spherical start, 6 full steps, no safeguards).
Reported: median wall time over repeats, targets/s, ratio against rtsceres, and the worst
pointing error of each (the point at the returned distance vs the target, relative to the range).
numpy is held to one thread so that the comparison is one core against one core.
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import platform  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402
import scipy  # noqa: E402
from scipy.optimize import root  # noqa: E402

import rtsceres  # noqa: E402
from timing import cpu_description, median_run  # noqa: E402


def random_targets(rng, n, centre):
    hz = rng.uniform(0, 2 * np.pi, n)
    v = rng.uniform(0.05, np.pi - 0.05, n)
    r = 0.5 * 4000.0 ** rng.uniform(0, 1, n)
    return centre + r[:, None] * np.stack([np.sin(hz) * np.sin(v), np.cos(hz) * np.sin(v), np.cos(v)], axis=-1)


class NumpyChain:
    """l = C2^-1 Rz(-theta) C1^-1 Rz(-phi) C0^-1 p (the chain of eq. 10 inverted) and the residual
    f = l_xy / l_z of the EDM ray with its analytic Jacobian, in numpy."""

    def __init__(self, model: rtsceres.KinematicModel, tool: str = "edm"):
        j1, j2 = model.joints
        C0 = model.base @ rtsceres.Tz(j1.d) @ rtsceres.Rz(j1.gamma_offset)
        C1 = rtsceres.Tx(j1.a) @ rtsceres.Rx(j1.alpha) @ rtsceres.Tz(j2.d) @ rtsceres.Rz(j2.gamma_offset)
        C2 = rtsceres.Tx(j2.a) @ rtsceres.Rx(j2.alpha) @ model.tools[tool]
        self.I0, self.I1, self.I2 = (rtsceres.rigid_inverse(C) for C in (C0, C1, C2))
        self.centre = C0[:3, 3]

    def start(self, p):
        """Spherical-model start about the instrument centre (phi = atan2(E, N), theta = acos(H / r))."""
        rel = p - self.centre
        return np.arctan2(rel[..., 0], rel[..., 1]), np.arccos(rel[..., 2] / np.linalg.norm(rel, axis=-1))

    def residual(self, p0, phi, theta):
        """p0 = C0^-1 p, shape (..., 3); returns f (..., 2), J (..., 2, 2), l_z (...)."""
        A1, b1, A2, b2 = self.I1[:3, :3], self.I1[:3, 3], self.I2[:3, :3], self.I2[:3, 3]
        c1, s1, c2, s2 = np.cos(phi), np.sin(phi), np.cos(theta), np.sin(theta)
        p1 = np.stack([c1 * p0[..., 0] + s1 * p0[..., 1], -s1 * p0[..., 0] + c1 * p0[..., 1], p0[..., 2]], -1)
        d1 = np.stack([p1[..., 1], -p1[..., 0], np.zeros_like(phi)], -1)
        p2, d2 = p1 @ A1.T + b1, d1 @ A1.T
        p3 = np.stack([c2 * p2[..., 0] + s2 * p2[..., 1], -s2 * p2[..., 0] + c2 * p2[..., 1], p2[..., 2]], -1)
        d3 = np.stack([c2 * d2[..., 0] + s2 * d2[..., 1], -s2 * d2[..., 0] + c2 * d2[..., 1], d2[..., 2]], -1)
        e3 = np.stack([p3[..., 1], -p3[..., 0], np.zeros_like(theta)], -1)
        g, g_phi, g_theta = p3 @ A2.T + b2, d3 @ A2.T, e3 @ A2.T
        w = g[..., 2]
        f = g[..., :2] / w[..., None]
        J = np.stack([(g_phi[..., :2] - f * g_phi[..., 2:3]) / w[..., None],
                      (g_theta[..., :2] - f * g_theta[..., 2:3]) / w[..., None]], axis=-1)
        return f, J, w

    def to_joint1(self, p):
        return p @ self.I0[:3, :3].T + self.I0[:3, 3]


def scipy_aim(chain: NumpyChain, targets):
    out = np.empty((len(targets), 3))
    for k, p in enumerate(targets):
        p0 = chain.to_joint1(p)
        phi, theta = chain.start(p)

        def fun(q):
            f, J, _ = chain.residual(p0, np.float64(q[0]), np.float64(q[1]))
            return f, J

        sol = root(fun, [phi, theta], jac=True, method="hybr", options={"xtol": 1e-15})
        _, _, w = chain.residual(p0, np.float64(sol.x[0]), np.float64(sol.x[1]))
        out[k] = sol.x[0], sol.x[1], w
    return out.T


def numpy_newton_aim(chain: NumpyChain, targets, iterations: int = 6):
    p0 = chain.to_joint1(targets)
    phi, theta = chain.start(targets)
    for _ in range(iterations):
        f, J, _ = chain.residual(p0, phi, theta)
        det = J[:, 0, 0] * J[:, 1, 1] - J[:, 0, 1] * J[:, 1, 0]
        phi = phi - (J[:, 1, 1] * f[:, 0] - J[:, 0, 1] * f[:, 1]) / det
        theta = theta - (-J[:, 1, 0] * f[:, 0] + J[:, 0, 0] * f[:, 1]) / det
    _, _, w = chain.residual(p0, phi, theta)
    return np.mod(phi, 2 * np.pi), np.mod(theta, 2 * np.pi), w


def median_time(fn, repeats: int):
    """median_run with this thread's CPU time: everything here runs in the calling thread, so it is
    what one core spends."""
    return median_run(fn, repeats, cpu_clock=time.thread_time)


def worst_error(model, targets, centre, phi, theta, d):
    pts = model.edm_point(phi, theta, d)
    return float((np.linalg.norm(pts - targets, axis=-1) / np.linalg.norm(targets - centre, axis=-1)).max())


def machine() -> str:
    cpu = cpu_description()
    usable = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    return (f"{cpu}, nproc {usable} (of {os.cpu_count()}); python {platform.python_version()}, "
            f"numpy {np.__version__}, scipy {scipy.__version__}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--n", type=int, default=1_000_000)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--scipy-subset", type=int, default=2000)
    args = parser.parse_args()

    drv = rtsceres.VirtualRTS.random(0)
    model = drv.truth
    chain = NumpyChain(model)
    targets = random_targets(np.random.default_rng(1), args.n, chain.centre)
    print(f"machine: {machine()}")
    print(f"model: {drv!r}")
    print(f"N = {args.n} targets (0.5 m - 2 km), face I, median of {args.repeats} repeats\n")

    t_ref, ref = median_time(lambda: model.aim(targets), args.repeats)
    rows = [("rtsceres aim (C++, 1 thread)", args.n, t_ref, worst_error(model, targets, chain.centre, *ref))]

    m = min(args.n, args.scipy_subset)
    t_sp, sol = median_time(lambda: scipy_aim(chain, targets[:m]), max(1, min(3, args.repeats)))
    rows.append((f"scipy root per target (N={m}, extrap.)", m, t_sp,
                 worst_error(model, targets[:m], chain.centre, *sol)))

    t_np, sol = median_time(lambda: numpy_newton_aim(chain, targets), max(1, min(3, args.repeats)))
    rows.append(("numpy vectorised Newton (6 steps)", args.n, t_np, worst_error(model, targets, chain.centre, *sol)))

    print(f"{'contender':40s} {'wall [s] for N':>15s} {'targets/s':>11s} {'cpu [s] for N':>14s} "
          f"{'targets/s':>11s} {'x slower':>9s} {'worst rel err':>14s}")
    wall_ref, cpu_ref = args.n / t_ref[0], args.n / t_ref[1]
    for name, count, (wall, cpu), err in rows:
        scale = args.n / count
        print(f"{name:40s} {wall * scale:15.4f} {count / wall:11.4g} {cpu * scale:14.4f} {count / cpu:11.4g} "
              f"{cpu_ref / (count / cpu):9.1f} {err:14.2e}")
    print(f"\n(x slower: by CPU time.) goal: >= 1e6 targets/s on one core; rtsceres: {wall_ref / 1e6:.2f} M "
          f"targets/s wall, {cpu_ref / 1e6:.2f} M targets/s CPU ({'met' if min(wall_ref, cpu_ref) >= 1e6 else 'NOT met'})")
    if os.getloadavg()[0] > 1.0:
        print(f"note: load average {os.getloadavg()[0]:.2f}: other processes share the cores; the CPU time is the "
              "fairer measure")


if __name__ == "__main__":
    main()
