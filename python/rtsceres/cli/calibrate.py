"""Subcommands for a user's own recordings: calibrate, report, and plot from a recording.

  rtsceres calibrate rec.csv --out DIR [--grid grid.csv] [--noise survey | --sigma-angle 1 --angle-unit arcsec
                     --sigma-distance 0.001 --sigma-ppm 1.5 --sigma-pixel 0.1]
      extraction (Sec. 3.1), refinement under the sigmas (Sec. 4.3), and a report of what the data
      say (rtsceres.reports.calibration_report), the refined model, its URDF and the figures.
  rtsceres report model.json rec.csv --out DIR [--grid grid.csv]
      the same report for a model refined elsewhere (residuals, maps, instrument errors).
  rtsceres plot model.json --recording rec.csv --out fig.png
      the residual maps of a model on a recording (no truth instrument).
"""

from __future__ import annotations

import argparse

from rtsceres.cli.arguments import int_in
from rtsceres.common.noise import NoiseModel
from rtsceres.common.units import to_radians

__all__ = ["add_calibration_parsers", "noise_from_args"]

_SIGMAS = ("sigma_angle", "sigma_distance", "sigma_ppm", "sigma_pixel", "sigma_coordinate", "quantum",
           "camera_quantum")


def _non_negative(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not (value >= 0.0 and value < float("inf")):
        raise argparse.ArgumentTypeError(f"{text} must be a finite number >= 0")
    return value


def _positive(text: str) -> float:
    value = _non_negative(text)
    if value == 0.0:
        raise argparse.ArgumentTypeError(f"{text} must be a number > 0")
    return value


def noise_from_args(args) -> NoiseModel:
    """The sigmas of the refinement: --sigma-* (in --angle-unit, m, ppm, px, m) and --quantum, or the named --noise
    (survey: a 1" instrument, the default when no sigma is given)."""
    given = {name: getattr(args, name) for name in _SIGMAS if getattr(args, name) is not None}
    if not given:
        return NoiseModel.survey()
    if args.noise is not None:
        raise ValueError(f"--noise {args.noise} and --sigma-* exclude each other; pass the named noise or the "
                         "sigmas")
    return NoiseModel(angle=to_radians(given.get("sigma_angle", 0.0), args.angle_unit),
                      distance=given.get("sigma_distance", 0.0), distance_ppm=given.get("sigma_ppm", 0.0),
                      pixel=given.get("sigma_pixel", 0.0), coordinate=given.get("sigma_coordinate", 0.0),
                      quantum=given.get("quantum", 0.0), camera_quantum=given.get("camera_quantum"))


def _refinement_options(args) -> dict:
    options = {"max_iterations": args.max_iterations, "encoder_harmonics": args.encoder_harmonics}
    if args.translation_bound is not None:
        options["translation_bound"] = args.translation_bound
    if args.rotation_bound is not None:
        options["rotation_bound"] = to_radians(args.rotation_bound, args.angle_unit)
    if args.constant:
        options["constant"] = args.constant
    if args.edm_cyclic_wavelength is not None:
        options["edm_cyclic_wavelength"] = args.edm_cyclic_wavelength
    return options


def _print_summary(cal, report: str) -> None:
    from rtsceres.reports.calibration import GROUP_TITLES
    from rtsceres.reports.display_units import format_angle, format_length

    if cal.refined:
        r = cal.result
        print(f"refined in {r.iterations} iterations ({r.termination}), {1e3 * cal.time_s:.3g} ms with the "
              f"extraction, under {cal.noise!r}")
        print(cal.variance_check)
        from rtsceres.reports.calibration_report import resolution_note

        if resolution_note(cal):
            print(f"note: {resolution_note(cal)}")
        held = [e["name"] for e in r.identification if not e["estimated"]]
        if r.identification:
            print(f"sensor terms estimated: {', '.join(e['name'] for e in r.identification if e['estimated']) or 'none'}"
                  + (f"; held: {', '.join(held)}" if held else ""))
    for label, residuals in (("on the recording", cal.residuals), ("on the grid", cal.grid_residuals)):
        if residuals is None:
            continue
        for g, res in residuals.items():
            print(f"{GROUP_TITLES[g]} {label}: mean |r| {format_length(res.stats.mean)} (eq. 92), rms along the ray "
                  f"{format_length(res.along_rms)}, across it {format_angle(res.across_rms)}")
    print(f"wrote {report}")


def _calibrate(args) -> int:
    from rtsceres.reports.calibration import calibrate
    from rtsceres.reports.calibration_report import output_files, write_calibration_report
    from rtsceres.common.atomic_files import check_new
    import os

    if not args.overwrite and os.path.isdir(args.out):  # refuse before the work, not after it
        for name in output_files(refined=True, grid=bool(args.grid), figures=args.figures):
            check_new(os.path.join(args.out, name), False, "calibration report")
    recording = args.load_recording(args.recording)
    grid = args.load_recording(args.grid) if args.grid else None
    cal = calibrate(recording, noise=noise_from_args(args), grid=grid, sensors=args.sensors, method=args.method,
                    recording_name=args.recording, grid_name=args.grid or "the grid", **_refinement_options(args))
    report = write_calibration_report(cal, args.out, overwrite=args.overwrite, angle_unit=args.angle_unit,
                                      figures=args.figures)
    _print_summary(cal, report)
    return 0


def _report(args) -> int:
    from rtsceres.files.model_io import load_model
    from rtsceres.reports.calibration import assess
    from rtsceres.reports.calibration_report import write_calibration_report

    model = load_model(args.model)
    recording = args.load_recording(args.recording)
    grid = args.load_recording(args.grid) if args.grid else None
    cal = assess(model, recording, grid=grid, recording_name=args.recording, grid_name=args.grid or "the grid")
    report = write_calibration_report(cal, args.out, overwrite=args.overwrite, angle_unit=args.angle_unit,
                                      title=f"Report of {args.model}", figures=args.figures)
    _print_summary(cal, report)
    return 0


def _plot_from_recording(truth_plot):
    """`rtsceres plot`: with --recording the residual maps of the model on it, else `truth_plot`."""

    def plot(args) -> int:
        if not args.recording:
            return truth_plot(args)
        from rtsceres.files.model_io import load_model
        from rtsceres.reports.calibration import assess
        from rtsceres.reports.plots import plot_residual_maps

        model = load_model(args.model)
        cal = assess(model, args.load_recording(args.recording), recording_name=args.recording)
        axis_unit = "gon" if args.angle_unit in ("gon", "mgon") else "deg"
        written = plot_residual_maps(cal.residuals, args.out, overwrite=args.overwrite, axis_unit=axis_unit,
                                     title=f"{args.model} on {args.recording}: residuals per control position "
                                           "(model - recorded)")
        print(f"wrote {written}")
        return 0

    return plot


def _add_figures_option(p) -> None:
    p.add_argument("--no-figures", dest="figures", action="store_false",
                   help="leave the residual-map figures out (matplotlib takes seconds a figure): the numbers, "
                        "model files and URDF only, e.g. for a batch of calibrations")


def add_calibration_parsers(sub, add_common, load_recording) -> None:
    """Adds calibrate and report to the subcommands `sub`, and --recording to its plot; add_common
    adds the shared options, load_recording(path) is the CLI's reader of recording files."""
    p = sub.add_parser("calibrate", help="calibrate from your own recording: extraction, refinement under the "
                                         "instrument's sigmas, and a report of what the data say")
    p.add_argument("recording", help="recording of the paper's protocol (.csv or .npz; rtsceres record)")
    p.add_argument("--out", required=True, help="output directory: report.md, model files, URDF, figures")
    p.add_argument("--grid", help="a second recording (e.g. a grid of positions, rtsceres.record_grid) to "
                                  "cross-validate on")
    p.add_argument("--method", choices=("A", "B"), default="B", help="which points enter the cost (B: all)")
    p.add_argument("--sensors", choices=("identified", "all", "none"), default="identified",
                   help="sensor terms estimated with the geometry: those the recording identifies (default), all, "
                        "or none (the paper's rigid model)")
    p.add_argument("--encoder-harmonics", type=int_in(0, 64), default=2,
                   help="encoder harmonics 1..N are candidates on each axis (default 2)")
    p.add_argument("--edm-cyclic-wavelength", type=_positive,
                   help="the EDM's unit length [m], which makes its cyclic error a candidate")
    p.add_argument("--constant", action="append", metavar="PARAMETER",
                   help="hold a parameter or group fixed, e.g. base.tz, encoders, edm.scale_ppm (repeatable)")
    p.add_argument("--translation-bound", type=_positive, help="translations stay within +-this [m] (0.01)")
    p.add_argument("--rotation-bound", type=_positive, help="rotations stay within +-this, in --angle-unit")
    p.add_argument("--max-iterations", type=int_in(0, 1_000_000), default=100)
    g = p.add_argument_group("the instrument's sigmas, which weigh the observations (default: --noise survey)")
    g.add_argument("--noise", choices=("survey",),
                   help="named sigmas: survey (a 1\" instrument: 1\", 1 mm + 1.5 ppm, 0.1 px)")
    g.add_argument("--sigma-angle", type=_non_negative, help="pointing std per axis, in --angle-unit")
    g.add_argument("--sigma-distance", type=_non_negative, help="EDM std, constant part [m]")
    g.add_argument("--sigma-ppm", type=_non_negative, help="EDM std, part proportional to distance [ppm]")
    g.add_argument("--sigma-pixel", type=_non_negative, help="pixel std [px]")
    g.add_argument("--sigma-coordinate", type=_non_negative,
                   help="isotropic std of every point [m]: what the instrument model leaves out")
    g.add_argument("--quantum", type=_non_negative,
                   help="the resolution the coordinates were recorded at [m] (rounding; 0.0001 for 0.1 mm)")
    g.add_argument("--camera-quantum", type=_non_negative,
                   help="the resolution of the camera points where it differs from --quantum [m]; 0 for camera "
                        "points a driver computed in full precision (record --geocom)")
    _add_figures_option(p)
    add_common(p)
    p.set_defaults(func=_calibrate, load_recording=load_recording)

    p = sub.add_parser("report", help="report of a model on a recording (residuals, maps, instrument errors)")
    p.add_argument("model", help="model file (.json)")
    p.add_argument("recording", help="recording file (.csv or .npz)")
    p.add_argument("--out", required=True, help="output directory")
    p.add_argument("--grid", help="a second recording to cross-validate on")
    _add_figures_option(p)
    add_common(p)
    p.set_defaults(func=_report, load_recording=load_recording)

    plot = sub.choices["plot"]
    plot.add_argument("--recording", help="a recording (.csv or .npz): plot the model's residuals on it instead of "
                                          "its errors against a virtual instrument")
    plot.set_defaults(func=_plot_from_recording(plot.get_default("func")), load_recording=load_recording)
