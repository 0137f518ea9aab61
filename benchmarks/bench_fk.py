"""Batched forward kinematics: M poses/s for rtsceres and, in the same run, baselines.

Run: .venv/bin/python benchmarks/bench_fk.py [--n 1000000] [--repeats 7]

Contenders, all on the same random 2-joint RTS model and the same N (phi, theta) pairs:
- rtsceres KinematicModel.tool_pose (C++, constant parts composed once; a batch of 65,536 poses
  or more split over every core by default, and on one core with threads=1), with the kernel
  variant chosen for this CPU and with each other variant it runs (set_pose_kernel), each with a
  fresh output array and writing into a reused one (out=)
- the memory floor: numpy allocating and filling an (N, 4, 4) array, and filling a reused one.
  A fresh array costs the OS zeroing 128 bytes per pose on first touch, which no kernel avoids
- a vectorised numpy implementation of the same chain (eq. 10 as batched 4x4 products)
- pinocchio (called per pose), where installed
Reported: median wall time over repeats, M poses/s, ratio against rtsceres, max deviation; then
the floor ratio (a fill of the reused buffer against tool_pose(out=) into it, the two alternated in
one loop so that a busy machine slows both alike: 1.0 means tool_pose writes at the speed of the
fill), with the default thread count and with one thread, and the cost of one call of one pose / one point (median over batches of calls, us a call).
"""

from __future__ import annotations

import os

# One BLAS thread: OpenBLAS's idle threads spin after numpy's products and take the core the
# one-threaded contenders below run on (a 2-core machine showed them in every profile).
for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import platform  # noqa: E402
import statistics  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402
from scipy.spatial.transform import Rotation  # noqa: E402

import rtsceres  # noqa: E402
from timing import cpu_description, median_run  # noqa: E402


def random_model(seed: int = 0) -> rtsceres.KinematicModel:
    rng = np.random.default_rng(seed)

    def rigid(scale):
        T = np.eye(4)
        T[:3, :3] = Rotation.random(random_state=rng).as_matrix()
        T[:3, 3] = scale * rng.normal(size=3)
        return T

    joints = [rtsceres.DHJoint(*(rng.uniform(-1, 1, 4) * [0.01, 3, 0.01, 3])) for _ in range(2)]
    return rtsceres.KinematicModel(base=rigid(0.01), joints=joints, tools={"edm": rigid(0.01)})


def numpy_tool_poses(model: rtsceres.KinematicModel, phi: np.ndarray, theta: np.ndarray) -> np.ndarray:
    """Eq. 10 vectorised over N: M_B @ M_12(phi) @ M_23(theta) @ M_T as (N, 4, 4) products."""

    def links(j, q):
        g = q + j.gamma_offset
        c, s, ca, sa = np.cos(g), np.sin(g), np.cos(j.alpha), np.sin(j.alpha)
        M = np.zeros((q.size, 4, 4))
        M[:, 0, 0], M[:, 0, 1], M[:, 0, 2], M[:, 0, 3] = c, -s * ca, s * sa, j.a * c
        M[:, 1, 0], M[:, 1, 1], M[:, 1, 2], M[:, 1, 3] = s, c * ca, -c * sa, j.a * s
        M[:, 2, 1], M[:, 2, 2], M[:, 2, 3] = sa, ca, j.d
        M[:, 3, 3] = 1.0
        return M

    j1, j2 = model.joints
    return model.base @ links(j1, phi) @ links(j2, theta) @ model.tools["edm"]


def pinocchio_tool_poses(model, phi, theta):  # pragma: no cover - optional dependency
    import pinocchio as pin

    j1, j2 = model.joints
    pm = pin.Model()
    # Joint placements: base Tz(d1) Rz(o1) for joint 1 and Tx(a1) Rx(al1) Tz(d2) Rz(o2) for joint 2.
    p1 = pin.SE3(model.base @ rtsceres.Tz(j1.d) @ rtsceres.Rz(j1.gamma_offset))
    p2 = pin.SE3(rtsceres.Tx(j1.a) @ rtsceres.Rx(j1.alpha) @ rtsceres.Tz(j2.d) @ rtsceres.Rz(j2.gamma_offset))
    i1 = pm.addJoint(0, pin.JointModelRZ(), p1, "phi")
    i2 = pm.addJoint(i1, pin.JointModelRZ(), p2, "theta")
    tool = pin.SE3(rtsceres.Tx(j2.a) @ rtsceres.Rx(j2.alpha) @ model.tools["edm"])
    data = pm.createData()
    out = np.empty((phi.size, 4, 4))
    for k in range(phi.size):
        pin.forwardKinematics(pm, data, np.array([phi[k], theta[k]]))
        out[k] = (data.oMi[i2] * tool).homogeneous
    return out


def median_time(fn, repeats: int) -> tuple[float, np.ndarray]:
    """(median wall time, the last call's result): median_run without the CPU time."""
    (wall, _), result = median_run(fn, repeats)
    return wall, result


def per_call(fn, repeats: int, calls: int = 20_000) -> tuple[float, float]:
    """Median over `repeats` batches of `calls` calls of `fn`: microseconds a call, wall and CPU
    (the process's CPU time leaves out the time other processes of a shared machine take)."""
    fn()
    walls, cpus = [], []
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        for _ in range(calls):
            fn()
        walls.append((time.perf_counter() - t0) / calls)
        cpus.append((time.process_time() - c0) / calls)
    return 1e6 * statistics.median(walls), 1e6 * statistics.median(cpus)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--n", type=int, default=1_000_000)
    parser.add_argument("--repeats", type=int, default=7)
    args = parser.parse_args()

    model = random_model()
    rng = np.random.default_rng(1)
    phi, theta = rng.uniform(0, 2 * np.pi, args.n), rng.uniform(0, np.pi, args.n)
    print(f"machine: {cpu_description()}, {os.cpu_count()} cores; python {platform.python_version()}, numpy {np.__version__}")
    print(f"N = {args.n} poses, median of {args.repeats} repeats\n")

    best = rtsceres.pose_kernel()
    print(f"pose kernels: {', '.join(rtsceres.available_pose_kernels())} (automatic choice: {best})\n")
    t_ref, ref = median_time(lambda: model.tool_pose("edm", phi, theta), args.repeats)
    rows = [(f"rtsceres tool_pose [{best}]", t_ref, 0.0)]
    buffer = np.empty((args.n, 4, 4))
    t_out, got = median_time(lambda: model.tool_pose("edm", phi, theta, out=buffer), args.repeats)
    rows.append((f"rtsceres tool_pose(out=) [{best}]", t_out, float(np.abs(got - ref).max())))
    # The default splits a large batch over every core; threads=1 is the one-core kernel.
    try:
        model.tool_pose("edm", phi[:1], theta[:1], threads=1)
        has_threads = True
    except TypeError:  # a build from before the keyword, for before/after comparisons
        has_threads = False
    if has_threads:
        t, got = median_time(lambda: model.tool_pose("edm", phi, theta, threads=1), args.repeats)
        rows.append((f"rtsceres tool_pose threads=1 [{best}]", t, float(np.abs(got - ref).max())))
        t, got = median_time(lambda: model.tool_pose("edm", phi, theta, out=buffer, threads=1), args.repeats)
        rows.append((f"rtsceres tool_pose(out=) threads=1 [{best}]", t, float(np.abs(got - ref).max())))
    try:
        for kernel in reversed(rtsceres.available_pose_kernels()[:-1]):
            rtsceres.set_pose_kernel(kernel)
            t, got = median_time(lambda: model.tool_pose("edm", phi, theta), args.repeats)
            rows.append((f"rtsceres tool_pose [{kernel}]", t, float(np.abs(got - ref).max())))
            t, got = median_time(lambda: model.tool_pose("edm", phi, theta, out=buffer), args.repeats)
            rows.append((f"rtsceres tool_pose(out=) [{kernel}]", t, float(np.abs(got - ref).max())))
    finally:
        rtsceres.set_pose_kernel("auto")
    t_fill, _ = median_time(lambda: np.empty((args.n, 4, 4)).fill(1.0), args.repeats)
    rows.append(("floor: np.empty + fill", t_fill, float("nan")))
    t_fill, _ = median_time(lambda: buffer.fill(1.0), args.repeats)
    rows.append(("floor: fill a reused buffer", t_fill, float("nan")))
    t_np, got = median_time(lambda: numpy_tool_poses(model, phi, theta), max(3, args.repeats // 2))
    rows.append(("numpy batched 4x4 chain", t_np, float(np.abs(got - ref).max())))
    try:
        import pinocchio  # noqa: F401

        m = min(args.n, 100_000)
        t_pin, got = median_time(lambda: pinocchio_tool_poses(model, phi[:m], theta[:m]), 3)
        rows.append((f"pinocchio per pose (N = {m})", t_pin * args.n / m, float(np.abs(got - ref[:m]).max())))
    except ImportError:
        print("(pinocchio not installed: skipped)")

    # The floor ratio: fill and tool_pose(out=) alternated, each the median of its own runs; with
    # the default thread count (every core) and with one thread.
    def floor_ratio(**threads):
        fills, kernels, fill_cpu, kernel_cpu = [], [], [], []
        for _ in range(max(5, args.repeats)):
            c0, t0 = time.process_time(), time.perf_counter()
            buffer.fill(1.0)
            c1, t1 = time.process_time(), time.perf_counter()
            model.tool_pose("edm", phi, theta, out=buffer, **threads)
            c2, t2 = time.process_time(), time.perf_counter()
            fills.append(t1 - t0)
            kernels.append(t2 - t1)
            fill_cpu.append(c1 - c0)
            kernel_cpu.append(c2 - c1)
        return (statistics.median(fills) / statistics.median(kernels),
                statistics.median(fill_cpu) / statistics.median(kernel_cpu),
                *(1e9 * statistics.median(x) / args.n for x in (kernels, kernel_cpu, fills, fill_cpu)))

    floors = [("default threads", floor_ratio())]
    if has_threads:
        floors.append(("threads=1", floor_ratio(threads=1)))
    one_pose = per_call(lambda: model.tool_pose("edm", 0.1, 0.2), args.repeats)
    one = np.empty((4, 4))
    one_pose_out = per_call(lambda: model.tool_pose("edm", 0.1, 0.2, out=one), args.repeats)
    one_point = per_call(lambda: model.edm_point(0.1, 0.2, 5.0), args.repeats)
    # The baseline of a call: numpy allocating the (4, 4) array any one-pose call returns.
    one_empty = per_call(lambda: np.empty((4, 4)), args.repeats)

    print(f"{'contender':36s} {'time [s]':>10s} {'M poses/s':>10s} {'x slower':>9s} {'max |dev|':>10s}")
    for name, t, dev in rows:
        deviation = "-" if np.isnan(dev) else f"{dev:.1e}"
        print(f"{name:36s} {t:10.4f} {args.n / t / 1e6:10.2f} {t / t_ref:9.1f} {deviation:>10s}")
    print("\nfloor ratio, fill of the reused buffer / tool_pose(out=) in one loop (goal >= 0.9; CPU time sums "
          "every thread's):")
    for label, (ratio, ratio_cpu, kernel, kernel_cpu, fill, fill_cpu) in floors:
        print(f"  {label:16s} {ratio:.2f} wall, {ratio_cpu:.2f} CPU; per pose {kernel:.1f} ns (CPU {kernel_cpu:.1f}) "
              f"against the fill's {fill:.1f} ns (CPU {fill_cpu:.1f})")
    print(f"  load average {os.getloadavg()[0]:.1f}")
    print("one call, us wall (CPU):")
    for label, (wall, cpu) in (("tool_pose of one pose", one_pose), ("tool_pose(out=) of one pose", one_pose_out),
                               ("edm_point of one scalar", one_point), ("baseline: np.empty((4, 4))", one_empty)):
        print(f"  {label:30s} {wall:6.2f} ({cpu:.2f})  {wall / one_empty[0]:5.1f}x the baseline")
    print("  goal: one pose under 3 us")
    print("goal: >= 25 M poses/s on one core (the (N, 4, 4) output alone is 128 bytes per pose)")


if __name__ == "__main__":
    main()
