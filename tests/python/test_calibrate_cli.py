"""`rtsceres calibrate`, `rtsceres report` and `rtsceres plot --recording`: a user's own recording
on the command line, no truth instrument; and the one-line messages a real recording provokes."""

from __future__ import annotations

import numpy as np
import pytest

import rtsceres
from rtsceres.cli.commands import main

SEED = 5
#: Camera points 400 px apart on a noisy instrument (rtsceres.reports.workflow.NOISY_PIXEL_OFFSET).
PIXEL_OFFSET = 400.0
SECTIONS = ("## Summary", "## Residuals per observation group", "## Variance factor", "## Cross-validation on",
            "## Parameters", "## Instrument errors in surveying terms", "## Sensor terms", "## Files")


def run(capsys, *argv):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    driver = rtsceres.VirtualRTS.preset("survey", noise=rtsceres.NoiseModel.survey(seed=SEED))
    d = tmp_path_factory.mktemp("recordings")
    rec = rtsceres.record(driver, n_per_joint=15, pixel_offset=PIXEL_OFFSET)
    rec.save_csv(d / "rec.csv")
    phi, theta = rtsceres.evaluation_grid(12, 6)
    rtsceres.record_grid(driver, phi, theta, pixel_offset=PIXEL_OFFSET).save_csv(d / "grid.csv")
    return d


def test_calibrate_writes_the_report_and_refuses_to_replace_it(files, tmp_path, capsys):
    out = tmp_path / "cal"
    code, stdout, err = run(capsys, "calibrate", files / "rec.csv", "--grid", files / "grid.csv", "--out", out)
    assert code == 0, err
    assert "variance factor" in stdout and f"wrote {out / 'report.md'}" in stdout
    text = (out / "report.md").read_text()
    for section in SECTIONS:
        assert section in text, section
    assert "angle=1\"" in text  # the sigmas used are stated (NoiseModel.survey)
    assert {p.name for p in out.iterdir()} == {"report.md", "model_calibrated.json", "model_geometric.json",
                                               "rts.urdf", "fig_residuals.png", "fig_residuals_grid.png"}
    before = (out / "report.md").read_text()
    code, _, err = run(capsys, "calibrate", files / "rec.csv", "--out", out)
    assert code == 2 and "exists" in err and "--overwrite" in err and err.count("\n") == 1
    assert (out / "report.md").read_text() == before
    assert run(capsys, "calibrate", files / "rec.csv", "--out", out, "--overwrite")[0] == 0


def test_calibrate_takes_the_sigmas_from_the_flags(files, tmp_path, capsys):
    out = tmp_path / "sigmas"
    code, stdout, err = run(capsys, "calibrate", files / "rec.csv", "--out", out, "--sigma-angle", "2",
                            "--angle-unit", "arcsec", "--sigma-distance", "0.002", "--sigma-ppm", "1.5",
                            "--sigma-pixel", "0.2", "--quantum", "0.0001", "--sensors", "none")
    assert code == 0, err
    text = (out / "report.md").read_text()
    assert 'angle=2"' in text and "distance=2 mm + 1.5 ppm" in text and "pixel=0.2 px" in text
    assert "quantum=0.1 mm" in text
    # sigmas twice the noise: the variance factor falls below its interval, and the report says so
    assert "below: the residuals are smaller than the noise model says" in text
    assert "## Sensor terms" not in text  # sensors none: the paper's rigid model


def test_sigmas_without_the_recordings_rounding_are_told_to_add_it(files, tmp_path, capsys):
    """The recording's coordinates are rounded to 0.1 mm (NoiseModel.survey); sigmas without it call
    the camera points' along-ray direction noise-free, and the variance factor explodes."""
    code, stdout, err = run(capsys, "calibrate", files / "rec.csv", "--out", tmp_path / "q", "--sigma-angle", "1",
                            "--angle-unit", "arcsec", "--sigma-distance", "0.001", "--sigma-ppm", "1.5",
                            "--sigma-pixel", "0.1", "--sensors", "none")
    assert code == 0, err
    assert "above: the residuals are larger" in stdout and "pass --quantum 0.0001" in stdout
    assert "pass --quantum 0.0001" in (tmp_path / "q" / "report.md").read_text()


def test_named_noise_and_sigmas_exclude_each_other(files, tmp_path, capsys):
    code, _, err = run(capsys, "calibrate", files / "rec.csv", "--out", tmp_path / "x", "--noise", "survey",
                       "--sigma-angle", "1")
    assert code == 2 and "--noise survey and --sigma-* exclude each other" in err and err.count("\n") == 1


def test_report_and_plot_from_a_recording(files, tmp_path, capsys):
    from matplotlib.image import imread

    cal = tmp_path / "cal"
    assert run(capsys, "calibrate", files / "rec.csv", "--out", cal)[0] == 0
    model = cal / "model_calibrated.json"
    code, stdout, err = run(capsys, "report", model, files / "grid.csv", "--out", tmp_path / "rep")
    assert code == 0, err
    text = (tmp_path / "rep" / "report.md").read_text()
    assert "## Residuals per observation group" in text and "not refined here" in text
    png = tmp_path / "fig.png"
    code, stdout, err = run(capsys, "plot", model, "--recording", files / "grid.csv", "--out", png,
                            "--angle-unit", "gon")
    assert code == 0 and f"wrote {png}" in stdout, err
    assert imread(png).shape[0] > 100
    # the plot against a virtual instrument still works
    code, stdout, err = run(capsys, "plot", model, "--preset", "survey", "--out", tmp_path / "truth.png")
    assert code == 0, err


# --------------------------------------------------------------------------- one-line messages


def one_line(err: str) -> str:
    assert err.count("\n") == 1 and err.startswith("rtsceres: error: "), err
    return err


def test_a_csv_with_a_wrong_column_names_the_expected_column_line(files, tmp_path, capsys):
    bad = tmp_path / "bad.csv"
    bad.write_text((files / "rec.csv").read_text().replace("position,sweep,phi,theta,", "position,sweep,hz,v,"))
    code, _, err = run(capsys, "calibrate", bad, "--out", tmp_path / "o")
    assert code == 2
    assert "expected the column line 'position,sweep,phi,theta,tool,u,v,d,x,y,z'" in one_line(err)


def test_a_recording_without_camera_points(files, tmp_path, capsys):
    lines = [ln for ln in (files / "rec.csv").read_text().splitlines()
             if ",cam," not in ln and not ln.startswith(("# pixels", "# cam_distance"))]
    nocam = tmp_path / "nocam.csv"
    nocam.write_text("\n".join(lines) + "\n")
    code, _, err = run(capsys, "calibrate", nocam, "--out", tmp_path / "o")
    assert code == 2 and "has no camera points (no 'cam' rows)" in one_line(err) and "record them" in err


def test_a_grid_without_the_sweeps(files, tmp_path, capsys):
    code, _, err = run(capsys, "calibrate", files / "grid.csv", "--out", tmp_path / "o")
    assert code == 2 and "has no joint-1 sweep" in one_line(err) and "rtsceres record" in err


def test_too_few_positions(files, tmp_path, capsys):
    rec = rtsceres.Recording.load_csv(files / "rec.csv")
    keep = np.ones(rec.n_positions, dtype=bool)
    keep[2:15] = False  # two positions left of the joint-1 sweep
    rec.select(keep).save_csv(tmp_path / "few.csv")
    code, _, err = run(capsys, "calibrate", tmp_path / "few.csv", "--out", tmp_path / "o")
    assert code == 2 and "joint-1 sweep has 2 positions" in one_line(err) and "--n-per-joint" in err


def test_a_missing_file_and_an_unknown_suffix(tmp_path, capsys):
    code, _, err = run(capsys, "calibrate", tmp_path / "none.csv", "--out", tmp_path / "o")
    assert code == 2 and "none.csv" in one_line(err)
    (tmp_path / "rec.txt").write_text("x\n")
    code, _, err = run(capsys, "calibrate", tmp_path / "rec.txt", "--out", tmp_path / "o")
    assert code == 2 and "recordings are .npz or .csv files" in one_line(err)


def test_camera_points_in_full_precision_are_told_to_drop_their_rounding(tmp_path, capsys):
    """Camera points a driver computed in full precision (record --geocom) against sigmas that round
    them: the along-ray directions are called noisy, and the note names --camera-quantum 0."""
    driver = rtsceres.VirtualRTS.preset(
        "survey", noise=rtsceres.NoiseModel(angle_arcsec=1.0, quantum_mm=0.1, camera_quantum=0.0, seed=SEED))
    rtsceres.record(driver, n_per_joint=15, faces=(1, 2), pixel_offset=PIXEL_OFFSET).save_csv(tmp_path / "rec.csv")
    sigmas = ("--sigma-angle", "1", "--angle-unit", "arcsec", "--quantum", "0.0001")
    code, stdout, err = run(capsys, "calibrate", tmp_path / "rec.csv", "--out", tmp_path / "a", *sigmas)
    assert code == 0, err
    assert "pass --camera-quantum 0" in stdout and "below" in stdout
    code, stdout, err = run(capsys, "calibrate", tmp_path / "rec.csv", "--out", tmp_path / "b", *sigmas,
                            "--camera-quantum", "0")
    assert code == 0, err
    assert "--camera-quantum" not in stdout and "camera_quantum=0 mm" in (tmp_path / "b" / "report.md").read_text()
