"""The command line: every subcommand end to end on files, and its errors."""

import json

import numpy as np
import pytest

import rtsceres
from rtsceres.cli.commands import main

#: A variance factor (chi^2 / dof) within this many of its standard deviations of its mean: a
#: correct refinement leaves it with probability ~6e-7.
VARIANCE_FACTOR_SIGMAS = 5.0


def run(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_record_extract_optimize_evaluate_export_show(tmp_path, capsys):
    rec, model, refined = tmp_path / "rec.csv", tmp_path / "model.json", tmp_path / "refined.json"
    assert run(capsys, "record", "--seed", "3", "--out", str(rec))[0] == 0
    code, out, _ = run(capsys, "extract", str(rec), "--out", str(model))
    assert code == 0 and "errors on the recording" in out
    code, out, _ = run(capsys, "optimize", str(model), str(rec), "--out", str(refined), "-v")
    assert code == 0 and "iteration   0" in out and "CONVERGENCE" in out
    # The refined model reproduces the instrument it was recorded from.
    driver = rtsceres.VirtualRTS.random(3)
    phi, theta = rtsceres.evaluation_grid(12, 6)
    assert rtsceres.model_error(rtsceres.load_model(str(refined)), driver, phi, theta).max < 1e-9
    code, out, _ = run(capsys, "evaluate", str(refined), "--seed", "3")
    assert code == 0 and "method B" in out
    code, out, _ = run(capsys, "evaluate", str(refined), str(rec))
    assert code == 0 and "compound" in out
    urdf, dh = tmp_path / "rts.urdf", tmp_path / "dh.csv"
    assert run(capsys, "export", str(refined), "--urdf", str(urdf), "--dh", str(dh))[0] == 0
    assert urdf.read_text().startswith("<?xml") and dh.read_text().count("\n") > 3
    code, out, _ = run(capsys, "show", str(refined), "--angle-unit", "deg")
    assert code == 0 and "alpha_i [deg]" in out and "| 1 | 90" in out


def test_optimize_with_the_instruments_noise(tmp_path, capsys):
    rec, model, refined = tmp_path / "rec.npz", tmp_path / "model.json", tmp_path / "refined.json"
    assert run(capsys, "record", "--seed", "4", "--out", str(rec), "--noise-angle", "1", "--angle-unit", "arcsec",
               "--noise-distance", "2e-5", "--noise-pixel", "0.05")[0] == 0
    assert run(capsys, "extract", str(rec), "--out", str(model))[0] == 0
    code, out, _ = run(capsys, "optimize", str(model), str(rec), "--out", str(refined), "--angle-unit", "arcsec",
                       "--sigma-angle", "1", "--sigma-distance", "2e-5", "--sigma-pixel", "0.05",
                       "--sigma-coordinate", "1e-6")
    assert code == 0 and "generalised least squares" in out
    factor = float(out.split("variance factor ")[1].split()[0])
    # The noise recorded is the noise given, except --sigma-coordinate (1e-6 m: it keeps the
    # covariances floor-free), which the recording does not have: its group's share of the
    # redundancy carries almost no residual. So 2 cost = chi^2 over the other groups' redundancy
    # r = dof - r_coordinates, and the factor 2 cost / dof has mean r / dof and standard
    # deviation sqrt(2 r) / dof (chi^2 with r degrees of freedom).
    dof = float(out.split("degrees of freedom")[0].rsplit("(", 1)[1])
    coordinates = float(out.split("coordinates     variance ratio")[1].split("redundancy ")[1].split(",")[0])
    r = dof - coordinates
    assert abs(factor - r / dof) < VARIANCE_FACTOR_SIGMAS * np.sqrt(2.0 * r) / dof, (factor, r, dof)


def test_demo_writes_the_report(tmp_path, capsys):
    out_dir = tmp_path / "demo"
    code, out, _ = run(capsys, "demo", "--out", str(out_dir), "--n-per-joint", "8")
    assert code == 0
    for table in ("Table 1", "Table 2", "Table 4", "Table 5", "Table 6", "Table 7"):
        assert table in out
    assert "collimation error c" in out
    report = (out_dir / "report.md").read_text()
    assert "## Instrument errors in surveying terms" in report
    assert "![Fig. 10 analogue](fig10_errors_simplified_dh.png)" in report
    model = json.loads((out_dir / "model_optimized.json").read_text())
    assert model["format"] == "rtsceres-model"
    # A second run into the same directory is refused, then allowed with --overwrite.
    code, _, err = run(capsys, "demo", "--out", str(out_dir), "--n-per-joint", "8")
    assert code == 2 and "--overwrite" in err
    assert run(capsys, "demo", "--out", str(out_dir), "--n-per-joint", "8", "--overwrite")[0] == 0


def test_noisy_demo_reports_the_parameter_uncertainty(tmp_path, capsys):
    out_dir = tmp_path / "noisy"
    code, out, _ = run(capsys, "demo", "--out", str(out_dir), "--n-per-joint", "8", "--noise-angle", "1",
                       "--angle-unit", "arcsec", "--noise-distance", "2e-5", "--noise-pixel", "0.05")
    assert code == 0 and "ordinary vs generalised least squares" in out
    report = (out_dir / "report.md").read_text()
    assert "## Parameter uncertainty (full grid)" in report and "|error| / std (GLS)" in report
    # noise-free: nothing to weigh, no such section
    code, out, _ = run(capsys, "demo", "--out", str(tmp_path / "clean"), "--n-per-joint", "8", "--noise", "none")
    assert code == 0 and "Parameter uncertainty" not in (tmp_path / "clean" / "report.md").read_text()


def test_errors_exit_non_zero_with_a_message(tmp_path, capsys):
    code, _, err = run(capsys, "extract", str(tmp_path / "missing.csv"), "--out", str(tmp_path / "m.json"))
    assert code == 2 and "missing.csv" in err
    bad = tmp_path / "bad.csv"
    bad.write_text("not a recording\n")
    code, _, err = run(capsys, "extract", str(bad), "--out", str(tmp_path / "m.json"))
    assert code == 2 and err.startswith("rtsceres: error:")
    with pytest.raises(SystemExit) as exit_info:  # refused while parsing, with the presets listed
        run(capsys, "record", "--preset", "nonexistent", "--out", str(tmp_path / "r.npz"))
    assert exit_info.value.code == 2 and "'plt300'" in capsys.readouterr().err
    rec = tmp_path / "r.npz"
    assert run(capsys, "record", "--out", str(rec))[0] == 0
    code, _, err = run(capsys, "record", "--out", str(rec))
    assert code == 2 and "overwrite" in err
    code, _, err = run(capsys, "export", str(tmp_path / "none.json"))
    assert code == 2


def test_noise_options_take_the_angle_unit(tmp_path, capsys):
    rec = tmp_path / "noisy.npz"
    assert run(capsys, "record", "--out", str(rec), "--noise-angle", "2", "--angle-unit", "arcsec")[0] == 0
    noisy = rtsceres.Recording.load_npz(str(rec))
    clean = rtsceres.record(rtsceres.VirtualRTS.preset("plt300"))
    deviation = np.abs(noisy.edm_points - clean.edm_points).max()
    assert 1e-7 < deviation < 1e-4  # 2" = 9.7e-6 rad at 1-2 m
