"""The report of a calibration from a user's own recording: what the data say, no truth needed.

`write_calibration_report(calibration, out_dir)` writes, all or none (atomic_files.atomic_directory):

- report.md: the recording and the sigmas; the residuals per observation group (EDM, camera) as
  eq. 92/93 and split along and across the ray (the paper's Sec. 5, "Alternative Error
  Formulation"), with their maps over Hz and V (Figs. 10/11 from the recorded points); the variance
  factor with its interval; the cross-validation on a second recording (Table 5's
  e_optimized,cross); the parameters of eq. 99 with their standard deviations; the instrument
  errors in surveying terms; the sensor terms with their verdicts; the optimiser's summary;
- model_calibrated.json (+ model_geometric.json after a refinement), rts.urdf;
- fig_residuals.png (+ fig_residuals_grid.png with a grid recording).

The calibration comes from rtsceres.reports.calibration (`calibrate`, or `assess` for a model
refined elsewhere). Two sections read the refinement's statistics, each in one function so that
richer statistics can replace them: :func:`variance_factor_section` and :func:`sensor_terms_table`.
"""

from __future__ import annotations

import os
from typing import Dict, List, Optional, Sequence

import numpy as np

from rtsceres.calibration.evaluation import ErrorStats
from rtsceres.calibration.parameters import is_angle, parameter_unit, parameter_values
from rtsceres.calibration.statistics import refinement_statistics, variance_factor_check
from rtsceres.common.atomic_files import atomic_directory, write_text
from rtsceres.common.units import from_radians
from rtsceres.files.model_io import save_model
from rtsceres.files.tables import (format_dh_table, format_transform_table, format_uncertainty_table,
                                   markdown_cell)
from rtsceres.files.urdf import save_urdf
from rtsceres.instrument.surveying_errors import format_instrument_errors, instrument_errors
from rtsceres.reports.instrument_error_sigmas import instrument_error_sigmas
from rtsceres.reports.calibration import GROUP_TITLES, GROUPS, Calibration, GroupResiduals, assess, calibrate
from rtsceres.reports.display_units import angle_unit, length_unit, plain
from rtsceres.reports.plots import plot_residual_maps

__all__ = ["calibrate", "assess", "Calibration", "write_calibration_report", "output_files", "recorded_resolution", "resolution_note", "variance_factor_section", "sensor_terms_table",
           "residual_table", "cross_validation_table", "SIGNIFICANCE"]

MODEL_FILE = "model_calibrated.json"
ASSESSED_FILE = "model.json"  # the model of a report without refinement (`assess`)
GEOMETRIC_FILE = "model_geometric.json"
URDF_FILE = "rts.urdf"
FIGURE = "fig_residuals.png"
GRID_FIGURE = "fig_residuals_grid.png"
#: |estimate| / sigma below this: a sensor term the data do not distinguish from zero (two sigma,
#: ~95 % for a normal estimate).
SIGNIFICANCE = 2.0


def output_files(*, refined: bool, grid: bool, figures: bool = True) -> List[str]:
    """The files :func:`write_calibration_report` writes for a calibration (`refined`: after
    `calibrate`, not `assess`; `grid`: with a cross-validation recording; `figures`: with the
    residual maps)."""
    return (["report.md", MODEL_FILE if refined else ASSESSED_FILE, URDF_FILE] + ([FIGURE] if figures else [])
            + ([GEOMETRIC_FILE] if refined else []) + ([GRID_FIGURE] if grid and figures else []))


# --------------------------------------------------------------------------- tables


def _table(header: Sequence[str], rows: Sequence[Sequence[str]], text_columns: Sequence[int] = ()) -> str:
    """A Markdown table, numbers right-aligned, the first column and `text_columns` left-aligned."""
    align = [":---" if i == 0 or i in text_columns else "---:" for i in range(len(header))]
    lines = ["| " + " | ".join(markdown_cell(h) for h in header) + " |", "| " + " | ".join(align) + " |"]
    lines += ["| " + " | ".join(markdown_cell(str(c)) for c in row) + " |" for row in rows]
    return "\n".join(lines)


def _pooled(residuals: Dict[str, GroupResiduals]) -> np.ndarray:
    return np.concatenate([residuals[g].distance.ravel() for g in GROUPS if g in residuals])


def _stats(residuals: Dict[str, GroupResiduals]) -> Dict[str, ErrorStats]:
    """Eq. 92/93 per group and pooled ("compound")."""
    out = {g: residuals[g].stats for g in GROUPS if g in residuals}
    out["compound"] = ErrorStats.of(_pooled(residuals))
    return out


def residual_table(sets: Dict[str, Dict[str, GroupResiduals]]) -> str:
    """One row per (model, observation group): the points, eq. 92/93 of |r|, its maximum, the rms
    and maximum of the along-ray part (a length) and of the across-ray part (an angle); each
    column in one unit chosen for its values. `sets`: {model label: observation_residuals(...)}."""
    rows = [(label, g, res[g]) for label, res in sets.items() for g in GROUPS if g in res]
    length_cols = {
        "mean ± std of |r| (eq. 92/93)": [v for *_, r in rows for v in (r.stats.mean, r.stats.std)],
        "max |r|": [r.stats.max for *_, r in rows],
        "rms along the ray": [r.along_rms for *_, r in rows],
        "max abs along the ray": [r.along_max for *_, r in rows],
    }
    angle_cols = {"rms across the ray": [r.across_rms for *_, r in rows],
                  "max across the ray": [r.across_max for *_, r in rows]}
    units = {k: length_unit(v) for k, v in length_cols.items()}
    units.update({k: angle_unit(v) for k, v in angle_cols.items()})
    several = len(sets) > 1
    header = (["model"] if several else []) + ["observation group", "points"] + [
        f"{k} [{units[k][1]}]" for k in list(length_cols) + list(angle_cols)]

    def cell(key, value):
        return plain(value * units[key][0])

    body = []
    for label, g, r in rows:
        s = r.stats
        row = ([label] if several else []) + [GROUP_TITLES[g], str(r.n_points)]
        row += [f"{cell('mean ± std of |r| (eq. 92/93)', s.mean)} ± {cell('mean ± std of |r| (eq. 92/93)', s.std)}",
                cell("max |r|", s.max), cell("rms along the ray", r.along_rms),
                cell("max abs along the ray", r.along_max), cell("rms across the ray", r.across_rms),
                cell("max across the ray", r.across_max)]
        body.append(row)
    return _table(header, body, text_columns=(1,) if several else ())


def cross_validation_table(columns: Dict[str, Dict[str, GroupResiduals]]) -> str:
    """Table 5's layout: end effector x {column label: residuals}, eq. 92/93 (mean ± unbiased std)
    and the maximum, all in one unit chosen for the values so that the columns compare."""
    stats = {label: _stats(res) for label, res in columns.items()}
    scale, unit = length_unit([v for s in stats.values() for e in s.values() for v in (e.mean, e.std)])
    header = ["end effector"] + [f"{label}: mean ± std (max) [{unit}]" for label in columns]
    body = []
    for tool in GROUPS + ("compound",):
        if not all(tool in s for s in stats.values()):
            continue
        row = [GROUP_TITLES.get(tool, tool).replace(" points", "")]
        for s in stats.values():
            e = s[tool]
            row.append(f"{plain(e.mean * scale)} ± {plain(e.std * scale)} ({plain(e.max * scale)})")
        body.append(row)
    return _table(header, body)


# --------------------------------------------------------------------------- statistics sections


def variance_factor_section(result, stats=None) -> List[str]:
    """The variance factor of the refinement with its chi-square interval, the variance component
    of each noise group (angle readings, EDM, camera, coordinates) and what they mean
    (rtsceres.calibration.statistics.refinement_statistics, or `stats` already computed); Markdown
    lines."""
    if stats is None:
        try:
            stats = refinement_statistics(result)
        except (ValueError, TypeError):  # e.g. ordinary least squares: no a-priori sigmas to test
            stats = None
    check = stats.variance_factor if stats is not None else variance_factor_check(result)
    lo, hi = check.interval
    if check.inside:
        meaning = ("The residuals are as large as the sigmas predict: the noise model and the kinematic model "
                   "together explain the data.")
    elif check.factor > hi:
        meaning = ("The residuals are larger than the sigmas predict: either the sigmas are optimistic (raise them, "
                   "e.g. --sigma-coordinate for target centring and refraction, --quantum for a recording's "
                   "rounding) or the model lacks an effect of "
                   "the instrument (see the residual maps for structure over Hz and V).")
    else:
        meaning = ("The residuals are smaller than the sigmas predict: the sigmas are pessimistic (lower them), or "
                   "the recording rounds or smooths its values.")
    lines = [f"{check}.", "", meaning, ""]
    if stats is not None:
        rows = [[c.label, f"{c.estimate:.3g}", f"{c.redundancy:.1f}",
                 f"{c.interval[0]:.3g} .. {c.interval[1]:.3g}", c.verdict()] for c in stats.components]
        lines += ["Variance components by noise group (the ratio of each group's residuals to its stated "
                  "variance, sigma_g^2 / sigma_g,stated^2; 1 when the group's sigma is right):", "",
                  _table(["noise group", "variance ratio", "redundancy", "interval", "verdict"], rows,
                         text_columns=(0, 3, 4)), "",
                  f"Verdict: {stats.verdict}.", ""]
    lines += [f"The variance factor is 2 * final cost / redundancy, the weighted residuals' mean square; with "
              f"sigmas that describe the noise it lies in {lo:.3g} .. {hi:.3g} with probability "
              f"{100 * check.confidence:.0f} % (chi-square with {check.dof:.0f} degrees of freedom).", ""]
    return lines


#: Candidate output resolutions of a recording's coordinates (m): 1 mm .. 1 um.
RESOLUTIONS = (1e-3, 1e-4, 1e-5, 1e-6)


def _resolution(points) -> float:
    """The coarsest of RESOLUTIONS of which every coordinate of `points` is a multiple (to 1e-3 of
    it, round-off of the decimal file), or 0 if none."""
    points = np.asarray(points, dtype=float).ravel()
    for q in RESOLUTIONS:
        if points.size and np.all(np.abs(points / q - np.round(points / q)) < 1e-3):
            return q
    return 0.0


def recorded_resolution(recording, tool: str = "all") -> float:
    """The rounding a noise model should know: the coarsest of RESOLUTIONS of which every recorded
    coordinate (tool "all"), every EDM point ("edm") or every camera point ("cam") is a multiple,
    or 0 if none."""
    points = {"edm": [recording.edm_points], "cam": [recording.cam_points],
              "all": [recording.edm_points, recording.cam_points]}[tool]
    return _resolution(np.concatenate([np.asarray(p, dtype=float).ravel() for p in points]))


def resolution_note(cal: Calibration) -> str:
    """A sentence when the sigmas' rounding and the recording's disagree, else "": a rounding the
    sigmas leave out, or a rounding of the camera points that the recording's camera points lack."""
    if not cal.refined:
        return ""
    q = recorded_resolution(cal.recording)
    if q > 0.0 and cal.noise.quantum == 0.0:
        return (f"The recorded coordinates are multiples of {q * 1e3:g} mm, a rounding the sigmas leave out: it is "
                f"the only error of directions the other sigmas call noise-free (e.g. camera points along their "
                f"ray), so it inflates the variance factor; pass --quantum {q:g} (NoiseModel(quantum={q:g})).")
    if cal.noise.camera_quantum > 0.0 and recorded_resolution(cal.recording, "cam") < cal.noise.camera_quantum:
        return (f"The camera points are not rounded to {cal.noise.camera_quantum * 1e3:g} mm (a driver computed "
                f"them in full precision, as record --geocom does), yet the sigmas round them: that calls their "
                f"along-ray direction noisy and deflates the variance factor; pass --camera-quantum 0 "
                f"(NoiseModel(camera_quantum=0)).")
    return ""


def _sensor_scale(name: str):
    """(scale, unit) in which a sensor term reads: angles in arc seconds, the EDM scale in ppm,
    cyclic terms in mm, lens coefficients unitless."""
    if is_angle(name):
        return from_radians(1.0, "arcsec"), "arcsec"
    if name.startswith("edm.cyclic"):
        return 1e3, "mm"
    return 1.0, parameter_unit(name)


def sensor_terms_table(result, model=None) -> Optional[str]:
    """The candidate sensor terms of the refinement: term, estimate, sigma, |estimate| / sigma and
    the verdict of the refinement's test (``result.sensor_terms``: "estimated", "held:
    indistinguishable from zero (|z| = ... < 3)", "held: not identified by the recording ...").
    None if the refinement had no sensor terms."""
    verdicts = getattr(result, "sensor_terms", None)
    if not verdicts:
        return None
    rows = []
    for v in verdicts:
        scale, unit = _sensor_scale(v.name)
        has_sigma = np.isfinite(v.sigma) and v.sigma > 0
        rows.append([f"{v.name} [{unit}]", plain(v.estimate * scale, 4),
                     plain(v.sigma * scale) if has_sigma else "-",
                     f"{abs(v.z):.2f}" if np.isfinite(v.z) else "-", v.verdict])
    return _table(["term [unit]", "estimate", "sigma", "|estimate| / sigma", "verdict"], rows, text_columns=(4,))


def _insignificant_terms(result) -> List[str]:
    names = list(result.parameter_names)
    std = result.standard_deviations
    if std is None:
        return []
    out = []
    for entry in result.identification:
        name = entry["name"]
        if entry["estimated"] and name in names:
            i = names.index(name)
            if std[i] > 0 and abs(result.parameters[i]) / std[i] < SIGNIFICANCE:
                out.append(name)
    return out


# --------------------------------------------------------------------------- report


def _recording_lines(recording, name: str) -> str:
    sweep = np.asarray(recording.sweep)
    face = np.asarray(recording.face)
    parts = [f"{recording.n_positions} control positions"]
    sweeps = [f"{int(np.sum(sweep == k))} in the joint-{k} sweep" for k in (1, 2) if np.any(sweep == k)]
    if np.any(sweep == 0):
        sweeps.append(f"{int(np.sum(sweep == 0))} elsewhere (a grid)")
    parts.append(", ".join(sweeps))
    if np.any(face == 2):
        parts.append(f"{int(np.sum(face == 2))} in face II")
    d = ", ".join(f"{x:g}" for x in np.asarray(recording.edm_distances))
    c = recording.camera
    return (f"`{name}`: {'; '.join(parts)}; EDM distances {d} m; {np.asarray(recording.pixels).reshape(-1, 2).shape[0]} "
            f"pixels at ray length {float(recording.cam_distance):g} m; camera {c.width} x {c.height} px, "
            f"f = ({c.fu:g}, {c.fv:g}) px, c = ({c.cu:g}, {c.cv:g}) px.")


def _optimizer_summary(result) -> str:
    rows = [("iterations", result.iterations), ("termination", result.termination),
            ("time [s]", f"{result.time_s:.3g}"), ("initial cost (whitened)", f"{result.initial_cost:.4g}"),
            ("final cost (whitened)", f"{result.final_cost:.4g}"),
            ("residuals / free parameters", f"{result.num_residuals} / {result.num_parameters}"),
            ("Jacobian rank", result.rank), ("condition number", f"{result.condition:.3g}")]
    return _table(["quantity", "value"], rows, text_columns=(1,))


def _summary(cal: Calibration) -> List[str]:
    lines = []
    if cal.refined:
        check = cal.variance_check
        lines.append(f"- Variance factor {check.factor:.3g}, {100 * check.confidence:.0f} % interval "
                     f"{check.interval[0]:.3g} .. {check.interval[1]:.3g}: "
                     f"{'inside' if check.inside else 'outside'} (section Variance factor).")
    for g in GROUPS:
        if g in cal.residuals:
            r = cal.residuals[g]
            sl, ul = length_unit([r.along_rms])
            sa, ua = angle_unit([r.across_rms])
            lines.append(f"- {GROUP_TITLES[g]}: rms {plain(r.along_rms * sl)} {ul} along the ray, "
                         f"{plain(r.across_rms * sa)} {ua} across it.")
    if cal.geometric_residuals is not None:
        before, after = ErrorStats.of(_pooled(cal.geometric_residuals)), ErrorStats.of(_pooled(cal.residuals))
        scale, unit = length_unit([before.mean, after.mean])
        lines.append(f"- The refinement reduces the mean point error on the recording (eq. 92, both tools) from "
                     f"{plain(before.mean * scale)} {unit} (geometric extraction) to {plain(after.mean * scale)} {unit}.")
    if cal.grid_residuals is not None:
        on_rec, on_grid = ErrorStats.of(_pooled(cal.residuals)), ErrorStats.of(_pooled(cal.grid_residuals))
        scale, unit = length_unit([on_rec.mean, on_grid.mean])
        lines.append(f"- Cross-validation on `{cal.grid_name}`: mean point error {plain(on_grid.mean * scale)} {unit} "
                     f"against {plain(on_rec.mean * scale)} {unit} on the calibration recording.")
    return lines + [""]


def _parameter_section(cal: Calibration, angle_unit_name: str) -> List[str]:
    if not cal.refined or cal.result.standard_deviations is None:
        why = ("not refined here: `rtsceres calibrate` gives them" if not cal.refined else
               "; ".join(cal.result.notes) or "the refinement computed none")
        return ["Standard deviations: not available (" + why + ").", "",
                format_dh_table(cal.model, angle_unit=angle_unit_name), "",
                format_transform_table(cal.model, angle_unit=angle_unit_name), ""]
    held = [h for h in cal.result.held]
    return [f"The free parameters of the refinement with their a-priori standard deviations (under the sigmas "
            f"above); angles in {angle_unit_name}, lengths in m.", "",
            format_uncertainty_table({"estimate": cal.result}, angle_unit=angle_unit_name), "",
            *(["Held: " + "; ".join(held) + ".", ""] if held else []),
            "DH and transform tables of the refined model:", "",
            format_dh_table(cal.model, angle_unit=angle_unit_name), "",
            format_transform_table(cal.model, angle_unit=angle_unit_name), ""]


#: What report.md says where a residual map would be when it was left out.
_NO_FIGURES = "(Figure left out: written with figures=False / --no-figures.)"


def _report_text(cal: Calibration, angle_unit_name: str, title: str, figures: bool = True) -> str:
    parts = [f"# {title or 'Calibration report'}", "",
             "What the recorded data say about the model, without a reference instrument. Residual r = model "
             "point - recorded point at every recorded point (EDM at each recorded distance, eq. 11/74; camera at "
             "each recorded pixel and ray length, eq. 12/96), split as the paper's Sec. 5 proposes: along the ray "
             "from the tool origin (a distance error) and across it (the perpendicular part over the distance "
             "from the tool origin: an angle). Eq. 92/93: mean and unbiased standard deviation of |r|.", "",
             "Recording: " + _recording_lines(cal.recording, cal.recording_name), ""]
    if cal.grid is not None:
        parts += ["Cross-validation recording: " + _recording_lines(cal.grid, cal.grid_name), ""]
    if cal.refined:
        parts += [f"Refinement: geometric extraction (Sec. 3.1), then all parameters at once (Sec. 4.3, eq. 99) by "
                  f"generalised least squares under the sigmas `{cal.noise!r}` (pointing per axis, EDM a + b ppm, "
                  f"pixel); sensor terms: `{cal.sensors}`; {cal.time_s:.3g} s.", ""]
    else:
        parts += ["Model: given, not refined here (`rtsceres calibrate` refines one and adds the variance factor, "
                  "the standard deviations and the sensor terms' verdicts).", ""]
    parts += ["## Summary", "", *_summary(cal)]
    sets = {"refined": cal.residuals}
    if cal.geometric_residuals is not None:
        sets["geometric extraction"] = cal.geometric_residuals
    parts += ["## Residuals per observation group", "",
              "On the calibration recording; each column in one unit chosen for its values.", "",
              residual_table(sets if cal.refined else {"model": cal.residuals}), "",
              "Maps over Hz and V at the recorded positions (Figs. 10/11 from the recorded points): left the mean "
              "signed along-ray residual of each position's points, right the rms of their across-ray angles; "
              "each panel its own colour scale.", "",
              f"![residual maps]({FIGURE})" if figures else _NO_FIGURES, ""]
    parts += ["## Variance factor", ""]
    parts += variance_factor_section(cal.result, cal.statistics) + (
        [resolution_note(cal), ""] if resolution_note(cal) else []) if cal.refined else [
        "Not available: the model was not refined here (`rtsceres calibrate` refines one under the instrument's "
        "sigmas).", ""]
    if cal.grid_residuals is not None:
        columns = {}
        if cal.geometric_residuals is not None:
            columns["geometric, calibration recording"] = cal.geometric_residuals
        columns[f"{'refined' if cal.refined else 'model'}, calibration recording (e_optimized)"] = cal.residuals
        if cal.geometric_grid_residuals is not None:
            columns["geometric, cross-validation"] = cal.geometric_grid_residuals
        columns[f"{'refined' if cal.refined else 'model'}, cross-validation (e_optimized,cross)"] = cal.grid_residuals
        parts += [f"## Cross-validation on `{cal.grid_name}`", "",
                  "Table 5's layout: the model applied to a second recording it was not fitted to "
                  "(eq. 92/93 per end effector, method B: every recorded point).", "",
                  cross_validation_table(columns), "",
                  "Split along and across the ray:", "",
                  residual_table({"model": cal.grid_residuals}), "",
                  f"![cross-validation residual maps]({GRID_FIGURE})" if figures else _NO_FIGURES, ""]
    parts += ["## Parameters", "", *_parameter_section(cal, angle_unit_name)]
    sigmas = instrument_error_sigmas(cal.result) if cal.refined else None
    parts += ["## Instrument errors in surveying terms", "",
              format_instrument_errors(instrument_errors(cal.model), sigmas=sigmas), ""]
    parts += ["Standard deviations a priori, under the sigmas above: the parameters' covariance (the inverse of "
              "the refinement's normal matrix) propagated through each error's function of the parameters.", ""] \
        if sigmas is not None else ["Standard deviations: not available (the model was not refined here under the "
                                    "instrument's sigmas; `rtsceres calibrate` gives them).", ""]
    table = sensor_terms_table(cal.result) if cal.refined else None
    if table is not None:
        weak = _insignificant_terms(cal.result)
        parts += ["## Sensor terms", "",
                  "Candidates of the refinement (`sensors`); sigma a priori, under the sigmas above. Encoder "
                  "coefficients in arc seconds, the EDM scale in ppm, its cyclic terms in mm, lens coefficients "
                  "unitless.", "", table, ""]
        if weak:
            parts += [f"|estimate| / sigma below {SIGNIFICANCE:g}, not distinguishable from zero on this recording: "
                      f"{', '.join(weak)}. Hold them (`--constant NAME`) or record more (more positions, EDM "
                      "distances, an image grid) to determine them.", ""]
    if cal.refined:
        parts += ["## Refinement", "", _optimizer_summary(cal.result), "",
                  *([f"Note: {n}" for n in cal.result.notes] + [""] if cal.result.notes else [])]
    parts += ["## Files", "",
              f"- `{MODEL_FILE if cal.refined else ASSESSED_FILE}`: the {'refined ' if cal.refined else ''}model "
              "(docs/model-file.md)",
              *([f"- `{GEOMETRIC_FILE}`: the geometric extraction it started from"] if cal.geometric is not None
                else []),
              f"- `{URDF_FILE}`: the model for robot simulators (joint values are phi and theta)",
              *([f"- `{FIGURE}`: residual maps of the calibration recording"] if figures else []),
              *([f"- `{GRID_FIGURE}`: residual maps of the cross-validation recording"]
                if cal.grid_residuals is not None and figures else []), ""]
    return "\n".join(parts)


def write_calibration_report(calibration: Calibration, out_dir: str, *, overwrite: bool = False,
                             angle_unit: str = "rad", title: str = "", figures: bool = True) -> str:
    """Writes report.md, the model files, the URDF and the figures to `out_dir` (see the module
    docstring) and returns the path of report.md. All of them or none; existing files are replaced
    only with `overwrite` (else FileExistsError before anything is written). angle_unit: the unit
    of the parameter tables' angles; the maps' axes are in gon for "gon" / "mgon", else degrees.
    figures=False leaves the residual maps out (matplotlib takes seconds a figure; a batch of
    calibrations may want only the numbers), and report.md says so where they would be."""
    cal = calibration
    names = output_files(refined=cal.geometric is not None, grid=cal.grid_residuals is not None, figures=figures)
    axis_unit = "gon" if angle_unit in ("gon", "mgon") else "deg"
    with atomic_directory(out_dir, names, overwrite=overwrite, what="calibration report") as staging:
        path = lambda name: os.path.join(staging, name)  # noqa: E731
        provenance = {"recording": cal.recording_name, "positions": int(cal.recording.n_positions),
                      "errors_on_recording": {k: v.__dict__ for k, v in _stats(cal.residuals).items()}}
        if cal.refined:
            check = cal.variance_check
            provenance.update({"method": "geometric extraction (Sec. 3.1) and refinement (Sec. 4.3)",
                               "noise": repr(cal.noise), "sensors": cal.sensors,
                               "variance_factor": check.factor, "dof": check.dof,
                               "final_cost": cal.result.final_cost, "iterations": cal.result.iterations})
            save_model(cal.geometric, path(GEOMETRIC_FILE), overwrite=True,
                       provenance={"recording": cal.recording_name, "method": "geometric extraction (Sec. 3.1)"})
        save_model(cal.model, path(MODEL_FILE if cal.refined else ASSESSED_FILE), overwrite=True,
                   provenance=provenance)
        save_urdf(cal.model, path(URDF_FILE), overwrite=True)
        if figures:
            plot_residual_maps(cal.residuals, path(FIGURE), overwrite=True, axis_unit=axis_unit,
                               title=f"{cal.recording_name}: residuals per control position (model - recorded)")
        if cal.grid_residuals is not None and figures:
            plot_residual_maps(cal.grid_residuals, path(GRID_FIGURE), overwrite=True, axis_unit=axis_unit,
                               title=f"{cal.grid_name}: cross-validation residuals per control position")
        write_text(path("report.md"), _report_text(cal, angle_unit, title, figures), overwrite=True)
    return os.path.join(out_dir, "report.md")
