"""A calibration from a recording alone (rtsceres.reports.calibration, .calibration_report): the
residual split along and across the ray (the paper's Sec. 5), the cross-validation (Table 5's
e_optimized,cross), the report's sections and figures, the units chosen for the values, and the
one-line errors a real recording can provoke. References are numpy code in the tests."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import rtsceres
from rtsceres.calibration.statistics import refinement_statistics
from rtsceres.reports.calibration import assess, calibrate
from rtsceres.reports.calibration_report import (cross_validation_table, output_files,
                                                 sensor_terms_table, variance_factor_section,
                                                 write_calibration_report)
from rtsceres.reports.display_units import angle_unit, format_angle, format_length, length_unit

SEED = 3
#: Camera points 400 px apart, as the workflow takes them on a noisy instrument
#: (rtsceres.reports.workflow.NOISY_PIXEL_OFFSET): 0.1 px of noise on a 1 px baseline would turn
#: the camera by ~0.1 rad.
PIXEL_OFFSET = 400.0
#: The split is the same arithmetic on the same points in another order: agreement to a few ulp of
#: the millimetre residuals (m) and of the arc-second angles (rad).
SPLIT_TOLERANCE = 1e-15
#: The refinement must beat the geometric extraction on the instrument by at least this factor:
#: with 1" / 1 mm / 0.1 px noise the extraction leaves ~1.3 mm over the grid and the refinement
#: ~0.06-0.14 mm (9-20 times less); 4 leaves room for another seed without letting a refinement
#: that did nothing pass.
IMPROVEMENT = 4.0
#: Printed with three significant digits: a relative rounding of at most 5e-3.
DIGITS_3 = 5e-3
SECTIONS = ("## Summary", "## Residuals per observation group", "## Variance factor", "## Cross-validation on",
            "## Parameters", "## Instrument errors in surveying terms", "## Sensor terms", "## Refinement",
            "## Files")


@pytest.fixture(scope="module")
def driver():
    return rtsceres.VirtualRTS.preset("survey", noise=rtsceres.NoiseModel.survey(seed=SEED))


@pytest.fixture(scope="module")
def recording(driver):
    return rtsceres.record(driver, n_per_joint=15, pixel_offset=PIXEL_OFFSET)


@pytest.fixture(scope="module")
def grid(driver):
    phi, theta = rtsceres.evaluation_grid(12, 6)
    return rtsceres.record_grid(driver, phi, theta, pixel_offset=PIXEL_OFFSET)


@pytest.fixture(scope="module")
def cal(recording, grid):
    return calibrate(recording, noise="survey", grid=grid, recording_name="rec.csv", grid_name="grid.csv")


def numpy_split(model, rec):
    """{group: (r, along, across)} computed here: r = model point - recorded point; the EDM ray is the
    tool's z axis, the camera's the unit vector from the camera centre to the model point; across =
    |r - (r.e) e| / distance from the tool origin."""
    phi, theta = rec.phi, rec.theta
    out = {}
    T = model.tool_pose("edm", phi, theta)
    calc = model.edm_point(phi[:, None], theta[:, None], rec.edm_distances[None, :])
    r = calc - rec.edm_points
    z = T[:, None, :3, 2]
    along = np.einsum("nkc,nkc->nk", r, np.broadcast_to(z, r.shape))
    perp = r - along[..., None] * z
    reach = np.linalg.norm(calc - T[:, None, :3, 3], axis=-1)
    out["edm"] = (r, along, np.linalg.norm(perp, axis=-1) / reach)
    T = model.tool_pose("cam", phi, theta)
    calc = model.backproject(phi[:, None], theta[:, None], rec.pixels[None, :, 0], rec.pixels[None, :, 1],
                             rec.cam_distance)
    r = calc - rec.cam_points
    ray = calc - T[:, None, :3, 3]
    reach = np.linalg.norm(ray, axis=-1)
    e = ray / reach[..., None]
    along = np.sum(r * e, axis=-1)
    out["cam"] = (r, along, np.linalg.norm(r - along[..., None] * e, axis=-1) / reach)
    return out


def test_the_residual_split_matches_numpy(cal, recording):
    reference = numpy_split(cal.model, recording)
    for group, (r, along, across) in reference.items():
        res = cal.residuals[group]
        np.testing.assert_allclose(res.residual, r, rtol=0, atol=SPLIT_TOLERANCE)
        np.testing.assert_allclose(res.along, along, rtol=0, atol=SPLIT_TOLERANCE)
        np.testing.assert_allclose(res.across, across, rtol=0, atol=SPLIT_TOLERANCE)
        # the two parts are the whole residual (Pythagoras)
        np.testing.assert_allclose(res.along ** 2 + (res.across * res.reach) ** 2,
                                   np.sum(r ** 2, axis=-1), rtol=1e-9, atol=0)
        assert res.along_rms == pytest.approx(np.sqrt(np.mean(along ** 2)), rel=1e-12)
        assert res.across_max == pytest.approx(across.max(), rel=1e-12)


def test_the_residuals_are_those_of_the_noise(cal):
    """EDM noise 1 mm along the ray; pixel noise 0.1 px / 2600 px ~ 8" per axis across the camera ray."""
    assert 0.5e-3 < cal.residuals["edm"].along_rms < 2e-3
    cam_across_arcsec = np.degrees(cal.residuals["cam"].across_rms) * 3600
    assert 5.0 < cam_across_arcsec < 25.0


def test_the_cross_validation_matches_numpy(cal, grid):
    reference = numpy_split(cal.model, grid)
    for group, (r, along, _) in reference.items():
        d = np.linalg.norm(r, axis=-1).ravel()
        stats = cal.grid_residuals[group].stats
        assert stats.mean == pytest.approx(d.mean(), rel=1e-12)
        assert stats.std == pytest.approx(d.std(ddof=1), rel=1e-12)  # eq. 93, unbiased
        assert stats.max == pytest.approx(d.max(), rel=1e-12)
        assert cal.grid_residuals[group].along_rms == pytest.approx(np.sqrt(np.mean(along ** 2)), rel=1e-12)
    pooled = np.concatenate([np.linalg.norm(reference[g][0], axis=-1).ravel() for g in ("edm", "cam")])
    table = cross_validation_table({"cross": cal.grid_residuals})
    scale, unit = length_unit([pooled.mean(), pooled.std(ddof=1)])
    assert f"[{unit}]" in table.splitlines()[0]
    cell = next(row for row in table.splitlines() if row.startswith("| compound |")).split(" | ")[1]
    mean, rest = cell.split(" ± ")
    std, peak = rest.rstrip(" |").rstrip(")").split(" (")
    # three significant digits
    assert float(mean) == pytest.approx(pooled.mean() * scale, rel=DIGITS_3)
    assert float(std) == pytest.approx(pooled.std(ddof=1) * scale, rel=DIGITS_3)
    assert float(peak) == pytest.approx(pooled.max() * scale, rel=DIGITS_3)


def _reading_errors(model, truth, phi, theta, rec):
    """Mean |instrument point - model point| over the grid, both through their reading functions."""
    d = rec.edm_distances[None, :]
    edm = np.linalg.norm(truth.measure_edm(phi[:, None], theta[:, None], d)
                         - model.edm_point(phi[:, None], theta[:, None], d), axis=-1)
    u, v = rec.pixels[None, :, 0], rec.pixels[None, :, 1]
    cam = np.linalg.norm(truth.backproject(phi[:, None], theta[:, None], u, v, 1.0)
                         - model.backproject(phi[:, None], theta[:, None], u, v, 1.0), axis=-1)
    return edm.mean(), cam.mean()


def test_the_refined_model_is_much_closer_to_the_instrument_than_the_extraction(cal, driver, recording):
    truth = driver.with_noise(None)
    phi, theta = rtsceres.evaluation_grid()
    refined = _reading_errors(cal.model, truth, phi, theta, recording)
    geometric = _reading_errors(cal.geometric, truth, phi, theta, recording)
    for r, g in zip(refined, geometric):
        assert r * IMPROVEMENT < g


def test_the_variance_factor_section_prints_the_check(cal):
    text = "\n".join(variance_factor_section(cal.result))
    stats = refinement_statistics(cal.result)
    check = stats.variance_factor  # the factor with the honest redundancy
    assert str(check) in text
    assert check.inside  # survey sigmas on survey noise: the factor lies in its interval
    for component in stats.components:  # one row per noise group, with its verdict
        assert f"| {component.label} | {component.estimate:.3g} |" in text and component.verdict() in text


def test_the_sensor_table_has_a_row_per_candidate_with_its_verdict(cal):
    table = sensor_terms_table(cal.result)
    header, _, *rows = table.splitlines()
    assert header == "| term [unit] | estimate | sigma | \\|estimate\\| / sigma | verdict |"
    assert len(rows) == len(cal.result.identification) == len(cal.result.sensor_terms)
    names = list(cal.result.parameter_names)
    for row, entry, term in zip(rows, cal.result.identification, cal.result.sensor_terms):
        cells = [c.strip() for c in row.strip("|").split(" | ")]
        assert cells[0].startswith(entry["name"] + " [") and term.name == entry["name"]
        assert cells[4] == term.verdict.replace("|", "\\|")  # Markdown escapes | in a cell
        if entry["estimated"]:
            i = names.index(entry["name"])
            ratio = abs(cal.result.parameters[i]) / cal.result.standard_deviations[i]
            assert cells[4] == "estimated" and float(cells[3]) == pytest.approx(ratio, abs=0.006)
        elif np.isfinite(term.z):  # held by the test: its |z| from the fit before it was held
            assert cells[4].startswith("held: ") and float(cells[3]) == pytest.approx(abs(term.z), abs=0.006)
            assert abs(term.z) < term.z_crit
        else:
            assert cells[4].startswith("held: ") and cells[2] == "-"


def test_a_report_without_figures_writes_every_other_file_and_says_where_they_were_left_out(cal, tmp_path):
    out = tmp_path / "report"
    write_calibration_report(cal, str(out), figures=False)
    text = (out / "report.md").read_text()
    names = sorted(p.name for p in out.iterdir())
    assert names == sorted(set(output_files(refined=True, grid=True)) - {"fig_residuals.png", "fig_residuals_grid.png"})
    assert names == sorted(output_files(refined=True, grid=True, figures=False))
    for section in SECTIONS:
        assert section in text, section
    assert ".png" not in text and text.count("Figure left out") == 2  # the map and the cross-validation map


def test_the_report_has_every_section_and_readable_figures(cal, tmp_path):
    from matplotlib.image import imread

    out = tmp_path / "report"
    path = write_calibration_report(cal, str(out))
    text = (out / "report.md").read_text()
    assert path == str(out / "report.md")
    for section in SECTIONS:
        assert section in text, section
    assert str(refinement_statistics(cal.result).variance_factor) in text
    assert sorted(p.name for p in out.iterdir()) == sorted(output_files(refined=True, grid=True))
    for name in ("fig_residuals.png", "fig_residuals_grid.png"):
        image = imread(out / name)
        assert image.ndim == 3 and image.shape[0] > 100 and image.shape[1] > 100
        assert image.std() > 0  # not a blank canvas
    assert "e-0" not in text.split("## Parameters")[0]  # residual and cross tables: plain numbers in chosen units
    refined = rtsceres.load_model(str(out / "model_calibrated.json"))
    np.testing.assert_allclose(refined.tool_pose("edm", 0.3, 1.2), cal.model.tool_pose("edm", 0.3, 1.2), atol=1e-12)
    # never replaced without overwrite, replaced with it
    with pytest.raises(FileExistsError, match="--overwrite"):
        write_calibration_report(cal, str(out))
    write_calibration_report(cal, str(out), overwrite=True)


def test_a_report_without_refinement_says_what_is_missing(cal, recording, tmp_path):
    judged = assess(cal.model, recording)
    write_calibration_report(judged, str(tmp_path / "r"))
    text = (tmp_path / "r" / "report.md").read_text()
    assert "## Variance factor" in text and "Not available: the model was not refined here" in text
    assert "## Sensor terms" not in text
    assert (tmp_path / "r" / "model.json").exists()


@pytest.mark.parametrize("value, expected", [(3e-7, "0.300 um"), (4.9e-4, "0.490 mm"), (2.5e-3, "2.50 mm"),
                                             (1.5, "1.50 m"), (2e-10, "0.200 nm"), (0.0, "0 mm")])
def test_lengths_read_in_a_unit_chosen_for_them(value, expected):
    assert format_length(value) == expected


@pytest.mark.parametrize("arcsec, expected", [(1.0, "1.00 arcsec"), (0.002, "2.00 mas"), (720.0, "0.200 deg")])
def test_angles_read_in_a_unit_chosen_for_them(arcsec, expected):
    assert format_angle(np.radians(arcsec / 3600)) == expected


def test_a_column_shares_one_unit_and_never_prints_an_exponent():
    scale, unit = length_unit([3e-7, 1e-8])
    assert unit == "um" and 3e-7 * scale == pytest.approx(0.3)
    assert angle_unit([0.0])[1] == "arcsec"
    for value in np.logspace(-12, 1, 40):
        assert "e" not in format_length(value).split()[0]


# --------------------------------------------------------------------------- what a real recording provokes


def without_camera(rec):
    return dataclasses.replace(rec, pixels=np.zeros((0, 2)), cam_points=np.zeros((rec.n_positions, 0, 3)))


def test_a_recording_without_camera_points_says_to_record_them(recording):
    with pytest.raises(ValueError, match=r"^rec\.csv has no camera points .*record them") as info:
        calibrate(without_camera(recording), recording_name="rec.csv")
    assert "\n" not in str(info.value)


def test_a_recording_without_the_sweeps_says_to_record_them(grid):
    with pytest.raises(ValueError, match=r"grid\.csv has no joint-1 sweep.*rtsceres record.*--grid") as info:
        calibrate(grid, recording_name="grid.csv")
    assert "\n" not in str(info.value)


def test_too_few_positions_says_how_many_are_needed(recording):
    keep = np.zeros(recording.n_positions, dtype=bool)
    keep[:15] = True  # the whole joint-1 sweep
    keep[15:17] = True  # two positions of the joint-2 sweep
    with pytest.raises(ValueError, match=r"joint-2 sweep has 2 positions; .*at least 3.*--n-per-joint") as info:
        calibrate(recording.select(keep), recording_name="rec.csv")
    assert "\n" not in str(info.value)


def test_a_grid_of_another_camera_says_to_use_the_same_zoom_level(recording, driver):
    camera = driver.camera
    other = rtsceres.CameraIntrinsics(fu=2 * camera.fu, fv=2 * camera.fv, cu=camera.cu, cv=camera.cv,
                                      width=camera.width, height=camera.height)
    grid = rtsceres.record_grid(driver, [0.0, 1.0], [1.0, 1.2], camera=other)
    with pytest.raises(ValueError, match=r"grid\.csv was recorded with another camera .*same zoom level"):
        calibrate(recording, grid=grid, recording_name="rec.csv", grid_name="grid.csv")


def test_a_calibration_without_sigmas_says_how_to_give_them(recording):
    with pytest.raises(ValueError, match=r"--noise survey or --sigma-angle"):
        calibrate(recording, noise=None)


def test_terms_the_data_cannot_tell_from_zero_are_held(cal, tmp_path):
    # 30 positions and two EDM distances cannot pin the EDM scale at 1 mm noise: the refinement's
    # test holds it (and the like), and the report says why, with the |z| it had.
    held = [t for t in cal.result.sensor_terms if not t.estimated and np.isfinite(t.z)]
    assert held
    write_calibration_report(cal, str(tmp_path / "w"))
    text = (tmp_path / "w" / "report.md").read_text()
    for term in held:
        assert f"{term.name} [" in text and term.verdict.replace("|", "\\|") in text
