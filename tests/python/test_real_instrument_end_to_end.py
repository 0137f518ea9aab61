"""A real instrument's data end to end, over 20 seeds on each of the two routes a user has:

* GeoCOM: a served instrument with survey noise and its positioning tolerance (the presets and
  random instruments, fu != fv and skew among them), recorded by ``rtsceres record --geocom`` over
  TCP with its camera file, calibrated by ``rtsceres calibrate``;
* an SDK's CSV: written by `numpy_theodolite` (an instrument in plain numpy, its own axis
  construction, none of rtsceres's kinematics): angle readings as controls, the points measured
  at the actual pointing, calibrated by ``rtsceres calibrate --noise survey``.

Each calibration is judged against the instrument itself, over `rtsceres.evaluation_grid()`
(eq. 92, method B, compound):

1. The refined model's error is what its own reported uncertainty predicts. The model error on
   the grid is, to first order, J d for a parameter error d (J the grid points' Jacobian): d is
   solved from the errors (they must lie in J's column space, `SPAN_TOLERANCE`), and
   q = d^T N d, with N the refinement's normal matrix (the inverse of the parameter covariance it
   reports), is chi-square with m (free parameters) degrees of freedom if that covariance is
   right. q must stay below its `Q_PROBABILITY` quantile.
2. The refined model is well below the geometric extraction's error (`RATIO_BOUND`).
3. The variance factor (the honest redundancy the report states) lies in its 95 % chi-square
   interval, computed here with scipy, in at least 19 of the 20 seeds (95 %).
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

import rtsceres
from numpy_theodolite import NumpyDriver, NumpyTheodolite, SurveyReadings, write_sdk_csv
from rtsceres.calibration.acquisition import protocol_pixels
from rtsceres.calibration.linearisation import linearise
from rtsceres.calibration.optimization import observations_from_recording
from rtsceres.calibration.point_jacobian import free_parameters, model_points, point_jacobian
from rtsceres.cli.commands import main
from rtsceres.files.camera_export import save_camera_info
from rtsceres.geocom.recorder import protocol_positions
from rtsceres.geocom.server import GeoComServer
from rtsceres.reports.calibration import calibrate

chi2 = pytest.importorskip("scipy.stats").chi2

SEEDS = range(20)
#: The served instruments, by seed: the survey preset and random instruments (fu != fv, skew;
#: axis errors of a few mrad). Not "imaging": its EDM scale and cyclic error act on measured
#: distances, and a GeoCOM recording's EDM points are at hand distances on the beam, so no
#: recording over GeoCOM can see them (tests/python/test_sensor_refinement.py finds them where a
#: recording can). Not the aligned "plt300": its fixed sweeps hold coordinates on one value of the
#: 0.1 mm output, whose rounding is then a bias rather than q^2 / 12 of noise, and its variance
#: factor comes out below the interval by design (docs/design.md; test_refinement_statistics.py).
PRESETS = ("survey", "random")
PIXEL_OFFSET = 400.0  # camera points 400 px apart: the camera's rotation well determined
#: Per seed, q = d^T N d beyond its 99.9 % quantile fails: 2 % for all 20 seeds of a route
#: together when the covariance is right, while a covariance 2x optimistic (q doubled) fails
#: nearly every seed.
Q_PROBABILITY = 0.999
#: The grid errors are rigid-body effects of the parameters: J d reproduces them to first order
#: in d (errors of ~1e-4 m against lever arms of ~1 m: ~1e-4 relative).
SPAN_TOLERANCE = 1e-3
#: Refined error / geometric error: measured 0.02 .. 0.4 on these instruments; the geometric
#: extraction uses the sweeps' circles only, the refinement every point with its sigma.
RATIO_BOUND = 0.5
#: The variance factor must lie in its 95 % interval in at least this many of the 20 seeds:
#: 95 %, the expected count. The seeds are fixed, so this is a regression bound (measured: 20 of
#: 20 over GeoCOM, 19 of 20 from the SDK's CSV, seed 14 at 0.901 against 0.909).
MIN_INSIDE = 19
GRID_STEP = 5  # every 5th position of evaluation_grid() for the Jacobian (252 positions)


def interval(dof: float):
    return chi2.ppf(0.025, dof) / dof, chi2.ppf(0.975, dof) / dof


def calibrate_cli(capsys, recording, out, *sigmas, figures=True):
    """`rtsceres calibrate` of `recording`; the figures (seconds of matplotlib a seed, no part of the
    numbers judged here) only where `figures`."""
    options = [] if figures else ["--no-figures"]
    assert main(["calibrate", str(recording), "--out", str(out), *sigmas, *options]) == 0, capsys.readouterr().err
    assert (out / "fig_residuals.png").is_file() == figures
    capsys.readouterr()
    provenance = json.loads((out / "model_calibrated.json").read_text())["provenance"]
    return (rtsceres.load_model(out / "model_calibrated.json"), rtsceres.load_model(out / "model_geometric.json"),
            provenance)


def judged(cli_model, geometric, provenance, recording, noise, truth, **options):
    """(refined error, geometric error, q, m, variance factor, its dof) of one calibration."""
    cal = calibrate(recording, noise=noise, **options)  # the CLI's refinement in-process, for its normal matrix
    phi, theta = rtsceres.evaluation_grid()
    # the CLI wrote the very model refined here (its file round-trips exactly)
    np.testing.assert_allclose(cli_model.tool_pose("cam", phi, theta), cal.model.tool_pose("cam", phi, theta),
                               rtol=0, atol=1e-12)
    refined_error = rtsceres.model_errors(cli_model, truth, phi, theta, "B")["compound"].mean
    geometric_error = rtsceres.model_errors(geometric, truth, phi, theta, "B")["compound"].mean

    result = cal.result
    names, rolls = free_parameters(result)
    N = linearise(result, result.observations, names=names, rolls=rolls, noise=result.noise,
                  start=result.start).normal
    grid = rtsceres.record_grid(truth, phi[::GRID_STEP], theta[::GRID_STEP], pixel_offset=PIXEL_OFFSET)
    obs = observations_from_recording(grid)
    e = (model_points(result.model, obs) - np.asarray(obs.measured)).reshape(-1)
    J = point_jacobian(result.model, obs, names, "manifold", rolls).reshape(-1, len(names))
    d, *_ = np.linalg.lstsq(J, e, rcond=None)
    assert np.linalg.norm(e - J @ d) <= SPAN_TOLERANCE * np.linalg.norm(e)
    return refined_error, geometric_error, float(d @ N @ d), len(names), provenance["variance_factor"], \
        provenance["dof"]


def check_route(rows, label):
    lines = [f"{label}: seed, refined / geometric error, q (m dof), variance factor (interval)"]
    inside = 0
    for seed, (refined, geometric, q, m, factor, dof) in rows:
        lo, hi = interval(dof)
        inside += lo <= factor <= hi
        lines.append(f"{seed:3d} {1e6 * refined:7.1f} / {1e6 * geometric:7.1f} um  q {q:5.1f} ({m})  "
                     f"{factor:.3f} ({lo:.3f} .. {hi:.3f})")
    report = "\n".join(lines)
    print(report)
    for seed, (refined, geometric, q, m, factor, dof) in rows:
        assert q <= chi2.ppf(Q_PROBABILITY, m), f"seed {seed}: the error exceeds its reported uncertainty\n{report}"
        assert refined <= RATIO_BOUND * geometric, f"seed {seed}: not well below the geometric model\n{report}"
    assert inside >= MIN_INSIDE, report


def served_instrument(seed):
    name = PRESETS[seed % len(PRESETS)]
    noise = rtsceres.NoiseModel.survey(seed=seed)
    if name == "random":
        served = rtsceres.VirtualRTS.random(seed, noise=noise).with_positioning_tolerance(
            rtsceres.instrument.presets.POSITIONING_TOLERANCE)
        truth = rtsceres.VirtualRTS.random(seed)
    else:
        served, truth = rtsceres.VirtualRTS.preset(name, noise=noise), rtsceres.VirtualRTS.preset(name)
    assert served.positioning_tolerance > 0.0  # the motors stop within a tolerance, as on an instrument
    return served, truth


#: What a GeoCOM recording holds (docs/real-instruments.md): angle readings with the encoder
#: noise (1"), EDM points at hand distances on the actual beam output at 0.1 mm, camera points
#: computed by the driver in full precision from the exterior orientation there.
GEOCOM_SIGMAS = ("--sigma-angle", "1", "--angle-unit", "arcsec", "--sigma-distance", "0", "--sigma-pixel", "0",
                 "--quantum", "0.0001", "--camera-quantum", "0")
GEOCOM_NOISE = rtsceres.NoiseModel(angle_arcsec=1.0, quantum_mm=0.1, camera_quantum=0.0)


def test_served_instruments_recorded_over_geocom_and_calibrated_by_the_cli(tmp_path, capsys):
    rows = []
    for seed in SEEDS:
        served, truth = served_instrument(seed)
        d = tmp_path / f"seed{seed}"
        d.mkdir()
        save_camera_info(served.camera, d / "cam.yaml", allow_skew=True)  # what serve --camera-out writes
        with GeoComServer(served, port=0) as server:  # 127.0.0.1, a port the OS picks; closed on exit
            code = main(["record", "--geocom", server.address, "--out", str(d / "rec.csv"), "--faces", "1,2",
                         "--pixel-offset", str(PIXEL_OFFSET), "--camera", str(d / "cam.yaml")])
        assert code == 0, capsys.readouterr().err
        recording = rtsceres.Recording.load_csv(d / "rec.csv")
        cli_model, geometric, provenance = calibrate_cli(capsys, d / "rec.csv", d / "cal", *GEOCOM_SIGMAS,
                                                         figures=seed == SEEDS[0])
        rows.append((seed, judged(cli_model, geometric, provenance, recording, GEOCOM_NOISE, truth)))
    check_route(rows, "GeoCOM")


def test_an_sdk_csv_of_an_independent_numpy_instrument_calibrated_by_the_cli(tmp_path, capsys):
    rows = []
    for seed in SEEDS:
        rng = np.random.default_rng(seed)
        instrument = NumpyTheodolite(rng)
        camera = rtsceres.CameraIntrinsics(**instrument.intrinsics)
        path = tmp_path / f"sdk{seed}.csv"
        write_sdk_csv(path, instrument, SurveyReadings(rng), protocol_positions(15, faces=(1, 2)), [1.0, 2.0],
                      protocol_pixels(camera, PIXEL_OFFSET), 1.0)
        recording = rtsceres.Recording.load_csv(path)
        cli_model, geometric, provenance = calibrate_cli(capsys, path, tmp_path / f"cal{seed}", "--noise", "survey",
                                                         figures=seed == SEEDS[0])
        rows.append((seed, judged(cli_model, geometric, provenance, recording, "survey",
                                  NumpyDriver(instrument, camera))))
    check_route(rows, "SDK CSV")
