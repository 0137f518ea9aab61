"""rtsceres command line: the paper's workflow and its parts.

  rtsceres demo --out DIR            record -> extract -> simplify -> optimise -> evaluate -> export
                                     (a 1" instrument with its noise; --noise none: exact data)
  rtsceres record --preset plt300 --out rec.npz
  rtsceres extract rec.npz --out model.json
  rtsceres optimize model.json rec.npz --out optimized.json
  rtsceres evaluate model.json (rec.npz | --preset NAME | --seed N)
  rtsceres export model.json --urdf rts.urdf --dh dh.csv
  rtsceres plot model.json --preset plt300 --out errors.png    (--recording rec.csv: residuals, no truth)
  rtsceres calibrate rec.csv --grid grid.csv --out DIR     your recording: refinement and report
  rtsceres report model.json rec.csv --out DIR
  rtsceres show model.json --angle-unit deg
  rtsceres render --scene scene.json --phi 0 --theta 90 --angle-unit deg --out shot.png
  rtsceres scan --scene scene.json --phi -5 5 --theta 85 95 --angle-unit deg --out cloud.ply
  rtsceres serve --preset survey --tcp 127.0.0.1:1212   a simulator behind GeoCOM
  rtsceres record --geocom tcp://HOST:PORT --out rec.csv [--camera cam.yaml] [--resume]
  rtsceres view model.json --scene scene.json        a live 3D view in the browser (serve --viewer too)
  rtsceres to-mcap rec.csv --out rec.mcap            a recording as MCAP (serve --log run.mcap: a session)

Angles are radians unless --angle-unit says otherwise (rad, deg, gon, mgon, arcsec).
"""

from __future__ import annotations

import argparse
import functools
import os
import sys
import types
from typing import Sequence

import numpy as np

import rtsceres
from rtsceres.cli.geocom import add_record_options, add_serve_parser
from rtsceres.cli.instrument_file import load_instrument
from rtsceres.cli.arguments import int_in, mark_defaults, resolve_defaults
from rtsceres.cli.protocol import add_protocol_options, protocol_options, refuse
from rtsceres.cli.imaging import add_imaging_parsers
from rtsceres.cli.calibrate import add_calibration_parsers
from rtsceres.cli.view import add_mcap_parser, add_view_parser
from rtsceres.common.units import ANGLE_UNITS, to_radians
from rtsceres.instrument.presets import PRESETS


# --------------------------------------------------------------------------- instruments & files

#: The default noise of ``serve``: each preset's own (`SURVEY_NOISE_PRESETS` get the survey
#: noise, every other instrument none).
PRESET_NOISE = "the preset's"
#: The presets that are a surveyor's 1" instrument: served with `NoiseModel.survey` by default.
SURVEY_NOISE_PRESETS = ("survey", "imaging")


def _noise(args) -> "rtsceres.GaussianNoise | rtsceres.NoiseModel | None":
    """--noise-angle/-distance/-pixel (Gaussian), else the named --noise (the command's default)."""
    angle = to_radians(args.noise_angle, args.angle_unit)
    if angle == 0 and args.noise_distance == 0 and args.noise_pixel == 0:
        name = args.noise or args.default_noise
        if name == PRESET_NOISE:  # serve: a surveyor's preset is served with a surveyor's noise
            own = not (getattr(args, "seed", None) is not None or getattr(args, "instrument", None)
                       or getattr(args, "model", None))
            name = "survey" if own and args.preset in SURVEY_NOISE_PRESETS else "none"
        return rtsceres.NoiseModel.survey(seed=args.noise_seed) if name == "survey" else None
    if args.noise is not None:
        raise ValueError(f"--noise {args.noise} and --noise-angle/--noise-distance/--noise-pixel exclude each other; "
                         "pass one of them")
    return rtsceres.GaussianNoise(angle=angle, distance=args.noise_distance, pixel=args.noise_pixel,
                                  seed=args.noise_seed)


def _instrument(args):
    """The virtual instrument chosen by --preset, --seed or --instrument FILE."""
    noise = _noise(args) if hasattr(args, "noise_angle") else None
    if getattr(args, "instrument", None):
        return load_instrument(args.instrument, noise=noise)
    if getattr(args, "seed", None) is not None:
        driver = rtsceres.VirtualRTS.random(args.seed)
        return driver.with_noise(noise) if noise else driver
    return rtsceres.VirtualRTS.preset(args.preset, noise=noise)


def _load_recording(path: str):
    if path.endswith(".npz"):
        return rtsceres.Recording.load_npz(path)
    if path.endswith(".csv"):
        return rtsceres.Recording.load_csv(path)
    raise ValueError(f"{path}: recordings are .npz or .csv files")


def _save_recording(recording, path: str, overwrite: bool) -> None:
    if path.endswith(".npz"):
        recording.save_npz(path, overwrite=overwrite)
    elif path.endswith(".csv"):
        recording.save_csv(path, overwrite=overwrite)
    else:
        raise ValueError(f"{path}: write recordings as .npz or .csv")


def _print_errors(errors: dict, label: str) -> None:
    print(f"{label} (eq. 92/93, metres):")
    for tool, stats in errors.items():
        print(f"  {tool:9s} {stats.mean:.4g} ± {stats.std:.4g}  (max {stats.max:.4g}, {stats.n} points)")


# --------------------------------------------------------------------------- subcommands


def _demo(args) -> int:
    from rtsceres.reports.report import exactness_line, write_report
    from rtsceres.reports.workflow import format_table5, run_workflow

    driver = _instrument(args)
    print(f"rtsceres {rtsceres.__version__}: the paper's workflow on {driver!r}\n"
          f"noise: {getattr(driver, 'noise', None) or 'none (exact data)'}\n")
    result = run_workflow(driver, n_per_joint=args.n_per_joint, verbose=args.verbose)
    u = args.angle_unit
    print(f"recorded {result.recording.n_positions} control positions by the paper's protocol "
          f"(camera points {result.pixel_offset:g} px apart); "
          f"joint axes {result.extraction.constellation.relation} "
          f"(distance {result.extraction.constellation.distance:.3g} m)\n")
    print("Table 1 analogue: DH parameters (geometric extraction)\n")
    print(rtsceres.format_dh_table(result.geometric, angle_unit=u))
    print("\nTable 2 analogue: base and tool transforms (geometric extraction)\n")
    print(rtsceres.format_transform_table(result.geometric, angle_unit=u))
    print(f"\nTable 4 analogue: model errors over {result.grid[0].size} control positions\n")
    print(rtsceres.format_comparison(result.table4))
    if result.noise_free is not None:
        print(f"\n{exactness_line(result)}")
    print("\nTable 5 analogue: optimised models (method B)\n")
    print(format_table5(result.table5))
    print("\nTable 6 analogue: DH parameters after optimisation on the full grid\n")
    print(rtsceres.format_dh_table(result.optimized_full.model, angle_unit=u))
    print("\nTable 7 analogue: base and tool transforms after optimisation on the full grid\n")
    print(rtsceres.format_transform_table(result.optimized_full.model, angle_unit=u))
    if result.optimized_gls is not None:
        print("\nparameter uncertainty on the full grid: ordinary vs generalised least squares (the instrument's "
              f"noise model; {result.gls_statistics.variance_factor})\n")
        print(rtsceres.format_uncertainty_table({"OLS": result.optimized_full, "GLS": result.optimized_gls},
                                                getattr(driver, "truth", None), angle_unit=u))
    if result.sensor_study is not None:
        from rtsceres.reports.sensor_study import format_study_errors

        print("\nbeyond the rigid pinhole: the noise-free imaging preset, rigid (sensors='none') vs with the "
              "sensor terms (errors over the control space, method B and the image corners)\n")
        print(format_study_errors(result.sensor_study))
    truth = getattr(driver, "truth", None)
    print("\ninstrument errors of the optimised model, in surveying terms"
          + (" (difference: from the instrument's own)\n" if truth is not None else "\n"))
    print(rtsceres.format_instrument_errors(rtsceres.instrument_errors(result.optimized_full.model),
                                            reference=rtsceres.instrument_errors(truth) if truth is not None else None))
    for label, r in (("two sweeps", result.optimized), ("full grid", result.optimized_full)):
        print(f"\noptimisation on the {label}: {r.iterations} iterations, {r.termination}, "
              f"{1e3 * r.time_s:.3g} ms, cost {r.initial_cost:.3g} -> {r.final_cost:.3g} m^2, "
              f"Jacobian rank {r.rank}, condition {r.condition:.3g}")
    if getattr(driver, "noise", None) is None:
        print("\n(noise-free data: the geometric model is already exact to round-off, so the refinement has "
              "nothing left to do; without --noise none the demo shows it at work on a noisy instrument)")
    report = write_report(result, args.out, overwrite=args.overwrite)
    print(f"\nwrote {report} with the model files, URDF, DH tables and figures in {args.out}/")
    return 0


def _record(args) -> int:
    if args.geocom:  # a real (or served) instrument, written as it goes
        from rtsceres.cli.geocom import record_from_instrument
        return record_from_instrument(args)
    refuse(args, geocom=False)
    options = protocol_options(args)
    driver = _instrument(args)
    recording = rtsceres.record(driver, **options)
    _save_recording(recording, args.out, args.overwrite)
    print(f"wrote {recording.n_positions} control positions from {driver!r} to {args.out}")
    return 0


def _extract(args) -> int:
    recording = _load_recording(args.recording)
    model = rtsceres.extract(recording, camera_axes=args.camera_axes)
    errors = rtsceres.calibration.evaluation.recording_errors(model, recording)
    rtsceres.save_model(model, args.out, overwrite=args.overwrite,
                        provenance={"method": f"geometric extraction (camera axes: {args.camera_axes})",
                                    "recording": os.path.abspath(args.recording),
                                    "errors_on_recording": {k: v.__dict__ for k, v in errors.items()}})
    _print_errors(errors, "errors on the recording")
    print(f"wrote {args.out}")
    return 0


def _optimize(args) -> int:
    model = rtsceres.load_model(args.model)
    recording = _load_recording(args.recording)

    def log(iteration, cost):
        if args.verbose:
            print(f"  iteration {iteration:3d}  cost {cost:.6e}")

    sigmas = dict(angle=to_radians(args.sigma_angle, args.angle_unit), distance=args.sigma_distance,
                  distance_ppm=args.sigma_ppm, pixel=args.sigma_pixel, coordinate=args.sigma_coordinate)
    noise = rtsceres.NoiseModel(**sigmas) if any(v != 0.0 for v in sigmas.values()) else None
    result = rtsceres.optimize(model, recording, method=args.method, rotations=args.rotations, gauge=args.gauge,
                               loss=args.loss, loss_scale=args.loss_scale, max_iterations=args.max_iterations,
                               callback=log, noise=noise, **_bounds(args))
    errors = rtsceres.calibration.evaluation.recording_errors(result.model, recording)
    rtsceres.save_model(result.model, args.out, overwrite=args.overwrite,
                        provenance={"method": "Ceres refinement (Sec. 4.3)", "start": os.path.abspath(args.model),
                                    "recording": os.path.abspath(args.recording),
                                    "final_cost": result.final_cost, "iterations": result.iterations,
                                    "termination": result.termination,
                                    "errors_on_recording": {k: v.__dict__ for k, v in errors.items()}})
    print(f"{result.iterations} iterations, {result.termination}, {1e3 * result.time_s:.3g} ms, "
          f"cost {result.initial_cost:.4g} -> {result.final_cost:.4g}{' (whitened)' if noise else ' m^2'}, "
          f"rank {result.rank}, "
          f"condition {result.condition:.3g}")
    if noise is not None:
        from rtsceres.calibration.statistics import refinement_statistics, variance_factor_check

        try:
            statistics = str(refinement_statistics(result))
        except ValueError as exc:  # e.g. gauge "free": the groups' test needs the fixed gauge
            statistics = f"{variance_factor_check(result)} (no variance components: {exc})"
        print(f"generalised least squares for {noise}: {statistics}")
    estimated = [e["name"] for e in result.identification if e["estimated"]]
    unseen = [e["name"] for e in result.identification if not e["estimated"]]
    if result.identification:
        print(f"sensor terms estimated: {', '.join(estimated) or 'none'}")
        if unseen:
            print(f"sensor terms held (not identified or constant): {', '.join(unseen)}")
    for note in result.notes:
        print(f"note: {note}")
    _print_errors(errors, "errors on the recording")
    print(f"wrote {args.out}")
    return 0


def _bounds(args) -> dict:
    """The refinement's parameter bounds given on the command line (the API's defaults otherwise)."""
    bounds = {}
    if args.translation_bound is not None:
        bounds["translation_bound"] = args.translation_bound
    if args.rotation_bound is not None:
        bounds["rotation_bound"] = to_radians(args.rotation_bound, args.angle_unit)
    if args.constant:
        bounds["constant"] = args.constant
    for name in ("sensors", "encoder_harmonics", "edm_cyclic_wavelength"):
        if getattr(args, name, None) is not None:
            bounds[name] = getattr(args, name)
    return bounds


def _evaluate(args) -> int:
    model = rtsceres.load_model(args.model)
    if args.recording:
        _print_errors(rtsceres.calibration.evaluation.recording_errors(model, _load_recording(args.recording)),
                      f"errors on {args.recording}")
        return 0
    driver = _instrument(args)
    phi, theta = rtsceres.evaluation_grid()
    for method in rtsceres.calibration.evaluation.METHODS:
        _print_errors(rtsceres.model_errors(model, driver, phi, theta, method),
                      f"method {method} over {phi.size} control positions of {driver!r}")
    return 0


def _export(args) -> int:
    model = rtsceres.load_model(args.model)
    if not (args.urdf or args.dh):
        raise ValueError("nothing to export: pass --urdf FILE and/or --dh FILE(.csv|.md)")
    if args.urdf:
        rtsceres.save_urdf(model, args.urdf, overwrite=args.overwrite,
                           body=None if args.kinematics_only else rtsceres.InstrumentBody())
        print(f"wrote {args.urdf}")
    if args.dh:
        rtsceres.save_dh_table(model, args.dh, overwrite=args.overwrite, pure=args.pure)
        print(f"wrote {args.dh}")
    return 0


def _plot(args) -> int:
    from rtsceres.reports.plots import plot_error_heatmaps

    model = rtsceres.load_model(args.model)
    driver = _instrument(args)
    written = plot_error_heatmaps({os.path.basename(args.model): model}, driver, args.out, method=args.method,
                                  overwrite=args.overwrite)
    print(f"wrote {written}")
    return 0


def _show(args) -> int:
    model = rtsceres.load_model(args.model)
    print(rtsceres.format_dh_table(model, angle_unit=args.angle_unit))
    print()
    print(rtsceres.format_transform_table(model, angle_unit=args.angle_unit))
    return 0


# --------------------------------------------------------------------------- parser


def _add_instrument(p, *, required: bool = False, preset: str = "plt300", noise: str = "none"):
    """The instrument options; returns the group of mutually exclusive instrument sources."""
    g = p.add_argument_group("instrument (virtual)")
    x = g.add_mutually_exclusive_group(required=required)
    x.add_argument("--preset", default=preset, choices=PRESETS,
                   help=f"VirtualRTS preset: {', '.join(PRESETS)} (default {preset})")
    x.add_argument("--seed", type=int, help="a random instrument with this seed")
    x.add_argument("--instrument", help="JSON file of VirtualRTS keyword arguments: axes, poses, errors, camera, "
                                        "zoom levels, sensor terms, dynamics (docs/instrument-file.md)")
    g.add_argument("--noise-angle", type=float, default=0.0, help="angle noise std, in --angle-unit")
    g.add_argument("--noise-distance", type=float, default=0.0, help="EDM distance noise std [m]")
    g.add_argument("--noise-pixel", type=float, default=0.0, help="pixel noise std [px]")
    default = (f"survey for --preset {' and '.join(SURVEY_NOISE_PRESETS)}, none otherwise" if noise == PRESET_NOISE
               else noise)
    g.add_argument("--noise", choices=("survey", "none"),
                   help=f"named noise: survey (a 1\" instrument, NoiseModel.survey) or none (default {default})")
    g.add_argument("--noise-seed", type=int, default=0, help="seed of the noise generator")
    p.set_defaults(default_noise=noise)
    return x


def _add_common(p) -> None:
    p.add_argument("--angle-unit", choices=ANGLE_UNITS, default="rad", help="unit of angles in and out (rad)")
    p.add_argument("--overwrite", action="store_true", help="replace existing output files")
    p.add_argument("-v", "--verbose", action="store_true", help="print the optimiser's iteration log")


class _Parser(argparse.ArgumentParser):
    """Usage errors as one line, like every other error of the CLI (exit 2)."""

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")

    def parse_known_args(self, args=None, namespace=None):
        namespace, extras = super().parse_known_args(args, namespace)
        return resolve_defaults(self, namespace), extras


def _positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not (value > 0 and np.isfinite(value)):
        raise argparse.ArgumentTypeError(f"{text} must be a finite number > 0")
    return value


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="rtsceres", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--version", action="version", version=f"rtsceres {rtsceres.__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    p = sub.add_parser("demo", help="the whole workflow on a virtual instrument, with a report")
    p.add_argument("--out", default="rtsceres-demo", help="output directory (default rtsceres-demo)")
    p.add_argument("--n-per-joint", type=int_in(3, 10_000), default=15, help="control positions per joint sweep (15)")
    _add_instrument(p, preset="survey", noise="survey")
    _add_common(p)
    p.set_defaults(func=_demo)

    p = sub.add_parser("record", help="record the paper's protocol from a virtual or a GeoCOM instrument")
    p.add_argument("--out", required=True, help="recording file (.npz or .csv)")
    add_protocol_options(p)
    _add_instrument(p)
    _add_common(p)
    add_record_options(p)
    mark_defaults(p)  # options given that a route cannot apply are refused (rtsceres.cli.protocol)
    p.set_defaults(func=_record)

    p = sub.add_parser("extract", help="geometric extraction of a model from a recording")
    p.add_argument("recording", help="recording file (.npz or .csv)")
    p.add_argument("--out", required=True, help="model file (.json)")
    p.add_argument("--camera-axes", choices=("exact", "paper"), default="exact")
    _add_common(p)
    p.set_defaults(func=_extract)

    p = sub.add_parser("optimize", help="Ceres refinement of a model on a recording")
    p.add_argument("model", help="start model (.json)")
    p.add_argument("recording", help="recording file (.npz or .csv)")
    p.add_argument("--out", required=True, help="optimised model file (.json)")
    p.add_argument("--method", choices=rtsceres.calibration.evaluation.METHODS, default="B",
                   help="which points enter the cost")
    p.add_argument("--rotations", choices=("manifold", "euler"), default="manifold")
    p.add_argument("--gauge", choices=("fixed", "free"), default="fixed")
    p.add_argument("--loss", choices=("none", "huber", "cauchy"), default="none")
    p.add_argument("--loss-scale", type=float, default=1e-3, help="robust loss scale [m]")
    p.add_argument("--max-iterations", type=int_in(0, 1_000_000), default=100)
    p.add_argument("--translation-bound", type=_positive_float,
                   help="every translation parameter stays within +-this [m] (default: the API's 0.01; widen it "
                        "for an instrument with larger offsets)")
    p.add_argument("--rotation-bound", type=_positive_float,
                   help="every rotation parameter stays within +-this, in --angle-unit (default: the API's)")
    p.add_argument("--constant", action="append", metavar="PARAMETER",
                   help="hold a parameter or group fixed, e.g. base.tz, tool.cam.translation, distortion, encoders, "
                        "edm.cyclic, camera.cam.k3 (repeatable)")
    p.add_argument("--sensors", choices=("identified", "all", "none"), default="identified",
                   help="sensor terms estimated with the geometry (lens distortion, encoder harmonics, EDM scale and "
                        "cyclic error): those the recording identifies (default), all, or none (the paper's model)")
    p.add_argument("--encoder-harmonics", type=int_in(0, 64), default=2,
                   help="encoder harmonics 1..N are candidates on each axis (default 2)")
    p.add_argument("--edm-cyclic-wavelength", type=_positive_float,
                   help="the EDM's unit length [m], which makes its cyclic error a candidate")
    g = p.add_argument_group("the instrument's noise, for generalised least squares (default: ordinary)")
    g.add_argument("--sigma-angle", type=float, default=0.0, help="pointing std per axis, in --angle-unit")
    g.add_argument("--sigma-distance", type=float, default=0.0, help="EDM std, constant part [m]")
    g.add_argument("--sigma-ppm", type=float, default=0.0, help="EDM std, part proportional to distance [ppm]")
    g.add_argument("--sigma-pixel", type=float, default=0.0, help="pixel std [px]")
    g.add_argument("--sigma-coordinate", type=float, default=0.0,
                   help="isotropic std of every point [m]: what the instrument model leaves out")
    _add_common(p)
    p.set_defaults(func=_optimize)

    p = sub.add_parser("evaluate", help="model errors against a recording or a virtual instrument")
    p.add_argument("model", help="model file (.json)")
    p.add_argument("recording", nargs="?", help="recording file; without it, a virtual instrument")
    _add_instrument(p)
    _add_common(p)
    p.set_defaults(func=_evaluate)

    p = sub.add_parser("export", help="URDF and DH tables of a model")
    p.add_argument("model", help="model file (.json)")
    p.add_argument("--urdf", help="URDF file to write")
    p.add_argument("--kinematics-only", action="store_true",
                   help="URDF without the nominal masses, inertias and shapes of a 5 kg instrument")
    p.add_argument("--dh", help="DH table to write (.csv or .md)")
    p.add_argument("--pure", action="store_true",
                   help="with --dh: the whole model as DH rows, base and tools as fixed rows")
    _add_common(p)
    p.set_defaults(func=_export)

    p = sub.add_parser("plot", help="error heat map of a model against a virtual instrument")
    p.add_argument("model", help="model file (.json)")
    p.add_argument("--out", required=True, help="PNG file")
    p.add_argument("--method", choices=rtsceres.calibration.evaluation.METHODS, default="B")
    _add_instrument(p)
    _add_common(p)
    p.set_defaults(func=_plot)

    p = sub.add_parser("show", help="print a model's DH, base and tool tables")
    p.add_argument("model", help="model file (.json)")
    _add_common(p)
    p.set_defaults(func=_show)
    instrument_of = types.SimpleNamespace(instrument=_instrument, noise=_noise)
    add_serve_parser(sub, functools.partial(_add_instrument, noise=PRESET_NOISE), instrument_of)
    add_imaging_parsers(sub, _add_instrument, _add_common, instrument_of)
    add_calibration_parsers(sub, _add_common, _load_recording)
    add_view_parser(sub, _add_instrument, instrument_of)
    add_mcap_parser(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args))
    except (ValueError, TypeError, FileExistsError, FileNotFoundError, OSError) as error:
        print(f"rtsceres: error: {error}", file=sys.stderr)
        return 2
