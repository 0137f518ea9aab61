"""Model refinement (paper Sec. 4.3): rtsceres (Ceres) against scipy, on the same start model.

Run: python benchmarks/bench_optimize.py [--repeats 21] [--quick] [--sensors | --calibration]

Data: the virtual PLT 300 (`VirtualRTS.preset("plt300")`), recorded with the paper's protocol
(two sweeps, 30 positions x 5 points: "paper") and on a full grid (60 x 34 positions, critical
regions included: "grid", 2040 positions x 5 points). Start: the instrument's true model with
every parameter moved by up to 2 mm / 5 mrad (fixed seed), kept with base alpha < pi so that the
paper's +-pi bound on Euler angles does not pin it (tests/cpp/test_optimize.cpp, EulerBoundAtPi).
Method B (all points), unit weights. These contenders fit the paper's rigid model (sensors="none"),
the one scipy's residuals implement.

"sensors": the imaging total station (`VirtualRTS.preset("imaging")`: lens distortion, encoder
harmonics, EDM scale and cyclic error) on the full grid (60 x 34, and 30 x 17) with a 3 x 3 image grid (corners, edge
centres, centre) and EDM readings at 0.5-3 m, reporting a pinhole camera; start: the geometric
extraction (every sensor term zero). rtsceres with the sensor terms (sensors="identified",
the default), on one thread and on two, against the rigid fit of the same data (sensors="none")
in the same run. The target is 100 ms on one thread for the 60 x 34 grid (2,040 positions, 36,720 points,
110,160 residuals, 35 parameters); "vs rigid" is the ratio that a shared machine's changing
speed leaves alone.

Contenders (all start from the same model, the paper's bounds: |t| <= 1e-2 m, |angle| <= pi):
- rtsceres.calibration.optimization.optimize, each rotations/gauge mode (analytic Jacobians) and
  manifold/fixed with automatic derivatives;
- scipy.optimize.least_squares(method="trf", bounds) on a vectorised numpy implementation of
  the same residuals, parametrised like the paper (eq. 99: 26 parameters, ZYX Euler angles),
  Jacobian by finite differences;
- scipy.optimize.minimize(method="SLSQP", bounds) on the paper's scalarised objective eq. 98
  (mean + unbiased std of the point distances, weights 1 and 1), same 26 parameters.

"calibration": a user's calibration end to end (`rtsceres calibrate`'s work,
rtsceres.reports.calibration): a noisy 30-position recording of the "survey" preset
(NoiseModel.survey, seed 1; the paper's two sweeps, camera points 400 px apart) through the
geometric extraction and the refinement under the survey sigmas (generalised least squares,
sensor terms identified), then the report with its figures and model files. Targets: the
calibration well under a second, the report under 10 s. `--calibration` runs this row alone.

Reported per problem: median wall time over repeats (per call, Python conversion included), the
ratio to rtsceres manifold/fixed measured in the same run, iterations or evaluations, final cost
1/2 sum |r|^2, eq. 92/93 on the fitted points (mean +- std of the distances) and the largest
point error against the truth over the full grid. The paper's MATLAB SQP took 1326 s.
"""

from __future__ import annotations

import argparse
import os
import platform
import time
import warnings

import numpy as np
import scipy
from scipy.optimize import least_squares, minimize

import rtsceres._core as core
from rtsceres.calibration.optimization import observations_from_recording, optimize
from timing import cpu_description, median_run

PAPER_SQP_SECONDS = 1326.0
TRANSLATION_BOUND = 1e-2
ROTATION_BOUND = np.pi


# ---------------------------------------------------------------------------------------------
# Data
# ---------------------------------------------------------------------------------------------


def perturbed(model, seed: int = 7):
    """Every parameter moved by up to 2 mm / 5 mrad; base alpha kept below pi (see docstring)."""
    for s in range(seed, seed + 100):
        rng = np.random.default_rng(s)
        m = model.copy()

        def move(T):
            P = T.copy()
            P[:3, :3] = T[:3, :3] @ core.euler_zyx_to_rotation(*rng.uniform(-5e-3, 5e-3, 3))
            P[:3, 3] += rng.uniform(-2e-3, 2e-3, 3)
            return P

        m.base = move(model.base)
        m.joints = [core.DHJoint(j.d + rng.uniform(-2e-3, 2e-3), j.gamma_offset + rng.uniform(-5e-3, 5e-3),
                                 j.a + rng.uniform(-2e-3, 2e-3), j.alpha + rng.uniform(-5e-3, 5e-3))
                    for j in model.joints]
        m.tools = {k: move(T) for k, T in model.tools.items()}
        if 0 < core.matrix_to_euler_pose(m.base)[0] < np.pi:
            return m
    raise RuntimeError("no start with base alpha in (0, pi)")


# ---------------------------------------------------------------------------------------------
# The same residuals in numpy (paper parametrisation: eq. 99 with ZYX Euler angles)
# ---------------------------------------------------------------------------------------------


def euler_rotation(a, b, g):
    ca, sa, cb, sb, cg, sg = np.cos(a), np.sin(a), np.cos(b), np.sin(b), np.cos(g), np.sin(g)
    return np.array([[cg * cb, cg * sb * sa - sg * ca, cg * sb * ca + sg * sa],
                     [sg * cb, sg * sb * sa + cg * ca, sg * sb * ca - cg * sa],
                     [-sb, cb * sa, cb * ca]])


def model_to_vector(model) -> np.ndarray:
    """The 26 parameters of eq. 99 (tools in name order: cam, edm), like OptimizeResult.parameters."""
    x = list(core.matrix_to_euler_pose(model.base))
    for j in model.joints:
        x += [j.d, j.gamma_offset, j.a, j.alpha]
    for name in sorted(model.tools):
        x += list(core.matrix_to_euler_pose(model.tools[name]))
    return np.array(x)


def vector_to_model(x: np.ndarray, like):
    m = like.copy()
    m.base = core.euler_pose_to_matrix(x[0:6])
    m.joints = [core.DHJoint(*x[6:10]), core.DHJoint(*x[10:14])]
    m.tools = {name: core.euler_pose_to_matrix(x[14 + 6 * k: 20 + 6 * k]) for k, name in enumerate(sorted(like.tools))}
    return m


class NumpyResiduals:
    """Vectorised eq. 10 for all observed points: residuals = model point - measured point."""

    def __init__(self, obs, tool_names):
        self.phi, self.theta = obs.phi, obs.theta
        self.measured = obs.measured
        tools = np.array(obs.tool)
        self.groups = [(k, np.flatnonzero(tools == name), obs.local[tools == name]) for k, name in
                       enumerate(tool_names)]
        self.n = len(tools)

    def points(self, x: np.ndarray) -> np.ndarray:
        v = np.empty((self.n, 3))
        for k, idx, local in self.groups:
            t = x[14 + 6 * k: 20 + 6 * k]
            v[idx] = local @ euler_rotation(*t[:3]).T + t[3:]
        for (d, o, a, al), q in ((x[10:14], self.theta), (x[6:10], self.phi)):
            ca, sa = np.cos(al), np.sin(al)
            y = ca * v[:, 1] - sa * v[:, 2]
            z = sa * v[:, 1] + ca * v[:, 2]
            xx = v[:, 0] + a
            g = q + o
            cg, sg = np.cos(g), np.sin(g)
            v = np.stack([cg * xx - sg * y, sg * xx + cg * y, z + d], axis=1)
        return v @ euler_rotation(*x[0:3]).T + x[3:6]

    def residuals(self, x: np.ndarray) -> np.ndarray:
        return (self.points(x) - self.measured).ravel()

    def distances(self, x: np.ndarray) -> np.ndarray:
        return np.linalg.norm(self.points(x) - self.measured, axis=1)

    def eq98(self, x: np.ndarray) -> float:
        d = self.distances(x)
        return float(np.mean(d) + np.std(d, ddof=1))


def bounds_of(x0: np.ndarray):
    lengths = np.zeros(26, dtype=bool)
    lengths[[3, 4, 5, 6, 8, 10, 12, 17, 18, 19, 23, 24, 25]] = True
    ub = np.where(lengths, TRANSLATION_BOUND, ROTATION_BOUND)
    return -ub, ub


# ---------------------------------------------------------------------------------------------
# Runs
# ---------------------------------------------------------------------------------------------


def machine() -> str:
    cpu = cpu_description()
    load = os.getloadavg() if hasattr(os, "getloadavg") else ("?",)
    return (f"{cpu}, nproc {os.cpu_count()}, load average {load[0]:.2f} (shared machine: times are noisy), "
            f"Python {platform.python_version()}, numpy {np.__version__}, scipy {scipy.__version__}")


def run(problem: str, rec, grid_rec, start, truth, repeats: int, quick: bool):
    obs = observations_from_recording(rec)
    tools = sorted(start.tools)
    fit = NumpyResiduals(obs, tools)
    grid = NumpyResiduals(observations_from_recording(grid_rec), tools)
    x0 = model_to_vector(start)
    lb, ub = bounds_of(x0)
    rows = []

    def summarise(label, seconds, x, evals, note=""):
        r = fit.residuals(x)
        d = fit.distances(x)
        rows.append((label, seconds[0], seconds[1], evals, 0.5 * float(r @ r), float(np.mean(d)),
                     float(np.std(d, ddof=1)), float(np.max(grid.distances(x))), note))

    many = max(3, repeats)
    for rotations, gauge, derivatives in (("manifold", "fixed", "analytic"), ("manifold", "free", "analytic"),
                                          ("euler", "fixed", "analytic"), ("euler", "free", "analytic"),
                                          ("manifold", "fixed", "automatic")):
        reps = many if derivatives == "analytic" else max(3, many // 4)
        seconds, r = median_run(lambda: optimize(start, rec, rotations=rotations, gauge=gauge,
                                                 derivatives=derivatives, sensors="none"), reps)
        summarise(f"rtsceres {rotations}/{gauge}" + (" autodiff" if derivatives == "automatic" else ""), seconds,
                  model_to_vector(r.model), f"{r.iterations} it", f"{r.termination}, rank {r.rank}/{r.num_parameters}, "
                  f"cond {r.condition:.2g}")

    reps = 1 if quick else (3 if problem == "grid" else 5)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        seconds, ls = median_run(lambda: least_squares(fit.residuals, x0, bounds=(lb, ub), method="trf",
                                                       x_scale="jac", ftol=1e-15, xtol=1e-15, gtol=1e-15,
                                                       max_nfev=2000), reps)
    summarise("scipy least_squares trf", seconds, ls.x, f"{ls.nfev} fev", f"status {ls.status}")

    if not (quick and problem == "grid"):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            seconds, sq = median_run(lambda: minimize(fit.eq98, x0, method="SLSQP", bounds=list(zip(lb, ub)),
                                                      options={"maxiter": 1000, "ftol": 1e-15}), 1)
        summarise("scipy SLSQP eq. 98", seconds, sq.x, f"{sq.nit} it", sq.message[:40])

    base = rows[0][1]
    n_pos = len(np.unique(np.stack([obs.phi, obs.theta]), axis=1).T)
    print(f"\n## {problem}: {n_pos} positions, {len(obs.phi)} points, start grid error "
          f"{np.max(grid.distances(x0)):.2e} m\n")
    print("| contender | median wall time | (CPU) | vs rtsceres | iterations | final cost [m^2] | eq. 92 mean [m] "
          "| eq. 93 std [m] | max grid error [m] | notes |")
    print("| :--- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | :--- |")
    for label, seconds, cpu, evals, cost, mean, std, gmax, note in rows:
        print(f"| {label} | {seconds * 1e3:.3f} ms | {cpu * 1e3:.3f} ms | {seconds / base:.3g}x | {evals} | {cost:.3e} "
              f"| {mean:.3e} | {std:.3e} | {gmax:.3e} | {note} |")
    print(f"| paper (MATLAB SQP, 4 processes) | {PAPER_SQP_SECONDS * 1e3:.0f} ms | | {PAPER_SQP_SECONDS / base:.3g}x "
          f"| | | 1.87e-05 | 7.26e-06 | | Table 5, compound (their data) |")


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeats", type=int, default=21, help="repeats of each rtsceres call (median)")
    parser.add_argument("--quick", action="store_true", help="one repeat of the scipy contenders, no SLSQP on the grid")
    parser.add_argument("--calibration", action="store_true", help="only the end-to-end calibration row")
    parser.add_argument("--sensors", action="store_true", help="only the sensor-term fits of the 60 x 34 grid")
    args = parser.parse_args()
    if args.sensors:
        from rtsceres.calibration.acquisition import evaluation_grid

        print(f"# rtsceres refinement benchmark\n\n{machine()}")
        run_sensors(*evaluation_grid(60, 34, exclude_critical=False), args.repeats)
        return
    if args.calibration:
        print(f"# rtsceres refinement benchmark\n\n{machine()}")
        run_calibration(args.repeats)
        return

    from rtsceres.calibration.acquisition import evaluation_grid, record, record_grid
    from rtsceres import VirtualRTS

    driver = VirtualRTS.preset("plt300")
    truth = driver.truth
    start = perturbed(truth)
    paper = record(driver)
    phi, theta = evaluation_grid(60, 34, exclude_critical=False)
    grid = record_grid(driver, phi, theta)
    print(f"# rtsceres refinement benchmark\n\n{machine()}\n")
    print("Start: the PLT 300 truth moved by up to 2 mm / 5 mrad per parameter; noise-free data; method B.")
    run("paper", paper, grid, start, truth, args.repeats, args.quick)
    run("grid", grid, grid, start, truth, max(3, args.repeats // 3), args.quick)
    run_sensors(phi, theta, max(3, args.repeats // 3))
    run_sensors(*evaluation_grid(30, 17, exclude_critical=False), max(3, args.repeats // 3))
    run_calibration(args.repeats)


#: The end-to-end targets (s): the calibration (extraction + refinement) and its report.
CALIBRATION_TARGET_S = 1.0
REPORT_TARGET_S = 10.0


def run_calibration(repeats: int):
    import tempfile

    from rtsceres import NoiseModel, VirtualRTS
    from rtsceres.calibration.acquisition import evaluation_grid, record, record_grid
    from rtsceres.calibration.statistics import variance_factor_check
    from rtsceres.reports.calibration import calibrate
    from rtsceres.reports.calibration_report import write_calibration_report

    driver = VirtualRTS.preset("survey", noise=NoiseModel.survey(seed=1))
    rec = record(driver, n_per_joint=15, pixel_offset=400.0)
    grid = record_grid(driver, *evaluation_grid(12, 6), pixel_offset=400.0)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for label, g in (("30 positions", None), ("30 positions + 72-position cross-validation grid", grid)):
            (wall, cpu), cal = median_run(lambda: calibrate(rec, noise="survey", grid=g), repeats)
            out = os.path.join(tmp, f"report{len(rows)}")
            t = time.perf_counter()
            write_calibration_report(cal, out)  # the first one imports matplotlib
            cold = time.perf_counter() - t
            (report_wall, report_cpu), _ = median_run(lambda: write_calibration_report(cal, out, overwrite=True),
                                                      max(3, repeats // 7))
            rows.append((label, wall, cpu, cal, report_wall, report_cpu, cold))
    print(f"\n## calibration: survey preset with survey noise, extraction + refinement + report "
          f"(targets: calibration < {CALIBRATION_TARGET_S:g} s, report < {REPORT_TARGET_S:g} s)\n")
    print("| recording | calibrate: median wall | (CPU) | iterations | variance factor | report: median wall | (CPU) "
          "| report, first call (imports matplotlib) |")
    print("| :--- | ---: | ---: | ---: | ---: | ---: | ---: | ---: |")
    for label, wall, cpu, cal, rwall, rcpu, cold in rows:
        print(f"| {label} | {wall * 1e3:.1f} ms | {cpu * 1e3:.1f} ms | {cal.result.iterations} | "
              f"{variance_factor_check(cal.result).factor:.3g} | {rwall:.2f} s | {rcpu:.2f} s | {cold:.2f} s |")


def run_sensors(phi, theta, repeats: int):
    from rtsceres import VirtualRTS, extract
    from rtsceres.calibration.acquisition import record, record_grid
    from rtsceres.reports.sensor_study import pinhole as reported

    driver = VirtualRTS.preset("imaging")
    c = driver.camera
    pinhole = reported(c)
    distances = tuple(np.linspace(0.5, 3.0, 6))
    rec = record_grid(driver, phi, theta, image_grid=(3, 3), camera=pinhole, edm_distances=distances)
    start = extract(record(driver, camera=pinhole, image_grid=(3, 3), edm_distances=distances))
    rng = np.random.default_rng(0)
    p, t = rng.uniform(-np.pi, np.pi, 200), rng.uniform(0.05, np.pi - 0.05, 200)

    def worst(model):
        e = [np.abs(model.edm_point(p, t, d) - driver.measure_edm(p, t, d)).max() for d in (0.5, 100.0)]
        e += [np.abs(model.backproject(p, t, u, v, d) - driver.backproject(p, t, u, v, d)).max()
              for d in (0.5, 100.0) for u, v in ((0, 0), (c.width - 1, c.height - 1), (c.cu, c.cv))]
        return max(e)

    rows = []
    fits = (("rigid (sensors='none')", "none", 1), ("with sensor terms (sensors='identified')", "identified", 1),
            ("with sensor terms, num_threads=2", "identified", 2))
    for label, sensors, threads in fits:
        seconds, r = median_run(lambda: optimize(start, rec, sensors=sensors, edm_cyclic_wavelength=1.5,
                                                 num_threads=threads), repeats)
        rows.append((label, seconds, r, worst(r.model)))
    base = rows[0][1][0]
    print(f"\n## sensors: imaging preset, {rows[0][2].num_positions} positions, {rows[0][2].num_points} points\n")
    print("| fit | median wall time | (CPU) | vs rigid | iterations | parameters | final cost [m^2] | max error vs "
          "instrument, 0.5-100 m [m] |")
    print("| :--- | ---: | ---: | ---: | ---: | ---: | ---: | ---: |")
    for label, (wall, cpu), r, err in rows:
        print(f"| {label} | {wall * 1e3:.1f} ms | {cpu * 1e3:.1f} ms | {wall / base:.3g}x | {r.iterations} | "
              f"{r.num_parameters} | {r.final_cost:.3e} | {err:.3e} |")


if __name__ == "__main__":
    main()
