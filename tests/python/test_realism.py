"""Driver realism: the NoiseModel (units, a + b ppm, quantisation, gross errors, seeds), two faces
(control mapping, recording, files, calibration from both) and zoom levels (driver, truth,
recording, extraction, refinement, model files)."""

import math

import numpy as np
import pytest

import rtsceres
from rtsceres import zoom as zoom_mod
from rtsceres.acquisition import record
from rtsceres import GaussianNoise, ModelRTS, NoiseModel, VirtualRTS, face_of, other_face
from rtsceres.zoom import zoom_tool
from rtsceres.evaluation import recording_distances
from rtsceres.recording import CSV_COLUMNS, CSV_COLUMNS_V2, Recording
from rtsceres.units import to_radians

pi = math.pi
ARCSEC = to_radians(1.0, "arcsec")
MGON = to_radians(1.0, "mgon")
# docs/design.md "Exactness": a noise-free extraction reproduces the instrument to 1e-9 m or better.
EXACT = 1e-9
# Rigid products on ~1 m coordinates: a few ulps of 1.
ROUND_OFF = 1e-14
N_SAMPLES = 20000
# Relative standard error of a sample std from n normal draws: 1 / sqrt(2 n) = 0.5 % for 20000;
# 4 % is 8 of them.
STD_RTOL = 0.04


# --------------------------------------------------------------------------------------------
# noise model
# --------------------------------------------------------------------------------------------


def test_noise_model_units_are_explicit():
    assert NoiseModel(angle_arcsec=1.0).angle == pytest.approx(ARCSEC, rel=1e-15)
    assert NoiseModel(angle_mgon=0.3).angle == pytest.approx(0.3 * MGON, rel=1e-15)
    assert NoiseModel(angle=1e-5).angle == 1e-5
    n = NoiseModel(distance_mm=1.0, distance_ppm=1.5, quantum_mm=0.1, outlier_rate=0.05, outlier_size_mm=5.0,
                   angle_quantum_arcsec=0.1, coordinate_mm=0.02, seed=3)
    assert (n.distance, n.quantum, n.outlier_size, n.coordinate) == pytest.approx((1e-3, 1e-4, 5e-3, 2e-5))
    assert n.angle_quantum == pytest.approx(0.1 * ARCSEC) and n.seed == 3
    assert n == NoiseModel(distance=1e-3, distance_ppm=1.5, quantum=1e-4, outlier_rate=0.05, outlier_size=5e-3,
                           angle_quantum=0.1 * ARCSEC, coordinate=2e-5, seed=3)
    assert len({n, n.replace(seed=3)}) == 1 and n.replace(seed=4) != n
    assert n.replace(distance_mm=2.0).distance == pytest.approx(2e-3)
    assert "ppm" in repr(n) and "outliers" in repr(n)
    assert NoiseModel().is_zero and not n.is_zero
    with pytest.raises(AttributeError, match="immutable"):
        n.angle = 0.0
    survey = NoiseModel.survey(seed=2)
    assert survey.angle == pytest.approx(ARCSEC) and survey.distance_ppm == 1.5 and survey.seed == 2


@pytest.mark.parametrize(
    "kw, message",
    [
        (dict(angle=1.0), "implausibly large.*arc seconds"),  # 1" passed as radians
        (dict(angle=1e-5, angle_arcsec=2.0), "only one of angle, angle_arcsec"),
        (dict(distance=2.0), "did you pass millimetres as metres"),
        (dict(outlier_rate=5.0), "probability"),
        (dict(outlier_rate=0.05), "needs the size"),
        (dict(pixel=-1.0), ">= 0"),
        (dict(distance_mm=float("nan")), "finite"),
        (dict(seed=-1), "seed"),
        (dict(angle="1\""), "number"),
    ],
)
def test_noise_model_rejects_bad_values(kw, message):
    with pytest.raises(ValueError, match=message):
        NoiseModel(**kw)


def test_gaussian_noise_still_works_and_draws_the_same_numbers():
    g = GaussianNoise(angle=2e-5, distance=1e-3, pixel=0.3, seed=7)
    a = VirtualRTS.random(3, noise=g)
    b = VirtualRTS.random(3, noise=NoiseModel.coerce(g))
    assert a.noise is g and isinstance(b.noise, NoiseModel)
    for field in ("edm_points", "cam_points"):
        np.testing.assert_array_equal(getattr(record(a), field), getattr(record(b), field))
    assert VirtualRTS.preset("ideal", noise="survey").noise == NoiseModel.survey()
    with pytest.raises(ValueError, match="GaussianNoise.angle .* implausibly large"):
        GaussianNoise(angle=5.0)
    with pytest.raises(ValueError, match="noise preset"):
        VirtualRTS(noise="lab")


def test_edm_noise_is_a_plus_b_ppm():
    noise = NoiseModel(distance_mm=1.0, distance_ppm=2.0, seed=1)
    drv = VirtualRTS.preset("ideal", noise=noise)
    for d in (1.0, 1000.0):
        p = drv.measure_edm(np.zeros(N_SAMPLES), pi / 2, d)
        err = np.linalg.norm(p, axis=-1) - d
        expected = 1e-3 + 2e-6 * d
        assert abs(np.std(err, ddof=1) / expected - 1) < STD_RTOL
        assert abs(np.mean(err)) < 5 * expected / math.sqrt(N_SAMPLES)


def test_coordinate_noise_quantisation_and_outliers():
    drv = VirtualRTS.preset("ideal")
    exact = drv.measure_edm(np.linspace(0, 6, N_SAMPLES), 1.2, 3.0)
    # isotropic coordinate noise
    noisy = drv.with_noise(NoiseModel(coordinate=2e-4, seed=2)).measure_edm(np.linspace(0, 6, N_SAMPLES), 1.2, 3.0)
    for k in range(3):
        assert abs(np.std(noisy[:, k] - exact[:, k], ddof=1) / 2e-4 - 1) < STD_RTOL
    # quantisation: every coordinate a multiple of the quantum, off by at most half of it
    q = 1e-4
    rounded = drv.with_noise(NoiseModel(quantum=q)).measure_edm(np.linspace(0, 6, N_SAMPLES), 1.2, 3.0)
    np.testing.assert_allclose(rounded / q, np.round(rounded / q), rtol=0, atol=1e-6)
    assert np.max(np.abs(rounded - exact)) <= q / 2 * (1 + 1e-9)
    assert np.max(np.abs(rounded - exact)) > 0.4 * q
    # gross errors: the given fraction of points, displaced by exactly the given size
    rate, size = 0.05, 5e-3
    gross = drv.with_noise(NoiseModel(outlier_rate=rate, outlier_size=size, seed=3)).measure_edm(
        np.linspace(0, 6, N_SAMPLES), 1.2, 3.0)
    moved = np.linalg.norm(gross - exact, axis=-1)
    hit = moved > size / 2
    np.testing.assert_allclose(moved[hit], size, rtol=1e-9)
    np.testing.assert_allclose(moved[~hit], 0.0, atol=ROUND_OFF)
    # binomial: the fraction is within 5 standard deviations sqrt(p (1 - p) / n) = 0.15 %
    assert abs(hit.mean() - rate) < 5 * math.sqrt(rate * (1 - rate) / N_SAMPLES)


def test_measure_reports_rounded_readings_with_a_plus_b_ppm():
    noise = NoiseModel(angle_arcsec=1.0, distance_mm=1.0, distance_ppm=1.5, angle_quantum_arcsec=0.1,
                       quantum_mm=0.1, seed=4)
    drv = VirtualRTS.preset("survey", noise=noise)
    exact = VirtualRTS.preset("survey")
    p = np.array([300.0, 400.0, 10.0])
    ref = exact.measure(p)
    ms = [drv.measure(p) for _ in range(1000)]
    for m in ms:
        assert abs(m.hz / (0.1 * ARCSEC) - round(m.hz / (0.1 * ARCSEC))) < 1e-6
        assert abs(m.slope_distance / 1e-4 - round(m.slope_distance / 1e-4)) < 1e-6
    dd = np.array([m.slope_distance - ref.slope_distance for m in ms])
    dv = np.array([m.v - ref.v for m in ms])
    # 1000 samples: the sample std is within 3.5 / sqrt(2000) = 8 % (3.5 sigma); the rounding
    # (uniform, std q / sqrt(12): 0.03 mm on 1.75 mm, 0.03" on 1") adds < 0.1 %
    assert abs(np.std(dd) / (1e-3 + 1.5e-6 * 500.1) - 1) < 0.08
    assert abs(np.std(dv) / ARCSEC - 1) < 0.08
    drv.reset_noise()
    assert drv.measure(p) == ms[0]


# --------------------------------------------------------------------------------------------
# faces
# --------------------------------------------------------------------------------------------


def test_face_mapping():
    phi, theta = other_face([0.0, 1.0, 6.0], [0.0, 1.0, pi])
    np.testing.assert_allclose(phi, [pi, 1.0 + pi, 6.0 + pi - 2 * pi], atol=ROUND_OFF)
    np.testing.assert_allclose(theta, [0.0, 2 * pi - 1.0, pi], atol=ROUND_OFF)
    # the paper's spelling phi - pi, -theta is the same pointing (mod 2 pi)
    p2, t2 = other_face(1.0, 1.0)
    assert math.remainder(p2 - (1.0 - pi), 2 * pi) == pytest.approx(0.0, abs=ROUND_OFF)
    assert math.remainder(t2 - (-1.0), 2 * pi) == pytest.approx(0.0, abs=ROUND_OFF)
    np.testing.assert_array_equal(face_of([0.0, 1.0, 4.0, -1.0]), [1, 1, 2, 2])
    # on the ideal instrument both faces see along the same line
    drv = VirtualRTS.preset("ideal")
    P1 = drv.measure_edm([0.3, 2.0], [1.0, 2.5], 5.0)
    P2 = drv.measure_edm(*other_face([0.3, 2.0], [1.0, 2.5]), 5.0)
    np.testing.assert_allclose(P1, P2, atol=ROUND_OFF * 10)


def test_record_in_both_faces():
    drv = VirtualRTS.preset("survey")
    rec = record(drv, 6, faces=(1, 2))
    assert rec.n_positions == 24 and rec.faces == (1, 2)
    np.testing.assert_array_equal(rec.face, [1] * 12 + [2] * 12)
    np.testing.assert_array_equal(rec.sweep, ([1] * 6 + [2] * 6) * 2)
    one = record(drv, 6)
    np.testing.assert_array_equal(rec.face_one().phi, one.phi)
    p2, t2 = other_face(one.phi, one.theta)
    np.testing.assert_allclose(rec.phi[12:], p2, atol=0)
    np.testing.assert_allclose(rec.theta[12:], t2, atol=0)
    np.testing.assert_array_equal(rec.sweep_indices(1, face=2), np.arange(12, 18))
    # the face-II points of the instrument's errors differ from the face-I ones: ~2 c (12") at 1 m
    diff = np.linalg.norm(rec.edm_points[12:18, 0] - rec.edm_points[:6, 0], axis=-1)
    assert np.all(diff > 1e-5) and np.all(diff < 1e-3)
    assert "face II: 12" in repr(rec)
    for bad in ((), (3,), (1, 1), "12"):
        with pytest.raises(ValueError, match="faces"):
            record(drv, faces=bad)


def test_calibration_from_both_faces_is_exact_noise_free():
    drv = VirtualRTS.preset("survey")
    rec = record(drv, faces=(1, 2))
    start = rtsceres.extract(rec.face_one())  # the extraction's sweeps must hold the other control fixed
    result = rtsceres.optimize(start, rec)  # the refinement uses both faces
    assert result.num_points == rec.n_positions * 5 == 300  # 2 EDM + 3 camera points per position
    phi, theta = rtsceres.evaluation_grid(24, 12)
    grid = rtsceres.record_grid(drv, phi, theta)
    assert recording_distances(result.model, grid, "compound").max() <= EXACT
    assert recording_distances(result.model, rec, "compound").max() <= EXACT


def test_two_face_recordings_round_trip_and_old_files_still_load(tmp_path):
    drv = VirtualRTS.random(2, noise=NoiseModel(angle=1e-5, distance=1e-4, seed=1))
    rec = record(drv, 4, faces=(1, 2))
    for save, load, name in ((rec.save_npz, Recording.load_npz, "r.npz"), (rec.save_csv, Recording.load_csv, "r.csv")):
        save(tmp_path / name)
        back = load(tmp_path / name)
        np.testing.assert_array_equal(back.face, rec.face)
        np.testing.assert_array_equal(back.cam_points, rec.cam_points)
        assert back.zoom is None
    lines = (tmp_path / "r.csv").read_text().splitlines()
    assert lines[0].endswith("format version: 2") and ",".join(CSV_COLUMNS_V2) in lines
    # face-I recordings keep the version-1 layout that older readers understand
    one = rec.face_one()
    one.save_csv(tmp_path / "one.csv")
    one.save_npz(tmp_path / "one.npz")
    assert (tmp_path / "one.csv").read_text().splitlines()[0].endswith("format version: 1")
    with np.load(tmp_path / "one.npz") as z:
        assert int(z["format_version"]) == 1 and "face" not in z.files
    assert Recording.load_npz(tmp_path / "one.npz").faces == (1,)
    assert ",".join(CSV_COLUMNS) in (tmp_path / "one.csv").read_text()
    # a bad face value names the line
    text = (tmp_path / "r.csv").read_text().splitlines()
    row = next(k for k, line in enumerate(text) if line.startswith("0,"))
    fields = text[row].split(",")
    fields[2] = "3"
    text[row] = ",".join(fields)
    (tmp_path / "bad.csv").write_text("\n".join(text) + "\n")
    with pytest.raises(ValueError, match=f"line {row + 1}: field face = 3"):
        Recording.load_csv(tmp_path / "bad.csv")


# --------------------------------------------------------------------------------------------
# zoom levels
# --------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def zoom_driver():
    return VirtualRTS.preset("survey", zooms=7)


def test_optimize_zooms_refines_the_plain_cam_tool_as_zoom_1(zoom_driver):
    noisy = zoom_driver.with_noise(NoiseModel(angle_arcsec=1.0, distance_mm=1.0, pixel=0.3, seed=4))
    recs = zoom_mod.record_zooms(noisy, levels=[1, 3], pixel_offset=400)
    model = zoom_mod.extract_zooms(recs)
    refined = zoom_mod.optimize_zooms(model, recs).model
    # With noise the refinement moves zoom 1's camera; the plain "cam" follows it.
    assert np.abs(refined.tools["cam@zoom1"] - model.tools["cam@zoom1"]).max() > 1e-9
    np.testing.assert_array_equal(refined.tools["cam"], refined.tools["cam@zoom1"])
    assert refined.cameras["cam"].fu == refined.cameras["cam@zoom1"].fu
    # with the noise given (generalised least squares), the same convergence; the zoom levels'
    # recordings share their controls, so each position holds several recordings' rows
    gls = zoom_mod.optimize_zooms(model, recs, noise=noisy.noise)
    assert gls.termination == "CONVERGENCE" and 0.3 < gls.variance_factor < 1.5
    np.testing.assert_array_equal(gls.model.tools["cam"], gls.model.tools["cam@zoom1"])
    # without zoom 1 there is nothing to alias: "cam" keeps its start value
    only3 = zoom_mod.optimize_zooms(model, {3: recs[3]}).model
    np.testing.assert_array_equal(only3.tools["cam"], model.tools["cam"])


def test_zoom_levels_of_the_driver(zoom_driver):
    drv = zoom_driver.with_noise(None)
    assert drv.zoom_levels == 7 and drv.zoom == 1
    focal = [drv.zoom_camera(k).fu for k in range(1, 8)]
    assert focal[0] == 2600.0 and focal[-1] == pytest.approx(78000.0) and np.all(np.diff(focal) > 0)
    assert drv.tools == ("edm", "cam") + tuple(zoom_tool(k) for k in range(1, 8))
    np.testing.assert_array_equal(drv.pose("cam@zoom1", 0.3, 1.0), drv.pose("cam", 0.3, 1.0))
    assert np.linalg.norm(drv.pose("cam@zoom7", 0, 0)[:3, 3] - drv.pose("cam", 0, 0)[:3, 3]) > 1e-3
    # backproject at a zoom level is that camera; the current level is settable
    c4 = drv.zoom_camera(4)
    p = drv.backproject(0.4, 1.2, c4.cu + 10, c4.cv, 2.0, zoom=4)
    drv.zoom = 4
    assert drv.camera.fu == c4.fu
    np.testing.assert_array_equal(drv.backproject(0.4, 1.2, c4.cu + 10, c4.cv, 2.0), p)
    T = drv.pose("cam@zoom4", 0.4, 1.2)
    np.testing.assert_allclose(p, T[:3, 3] + 2.0 * T[:3, :3] @ c4.ray(c4.cu + 10, c4.cv), atol=ROUND_OFF)
    assert "zoom levels=7 (current 4)" in repr(drv)
    for bad in (0, 8, 1.5, True):
        with pytest.raises(ValueError, match="zoom"):
            drv.zoom = bad
    # the truth has one camera tool per level and reproduces every one
    model = drv.truth
    assert sorted(model.cameras) == sorted(["cam"] + [zoom_tool(k) for k in range(1, 8)])
    phi, theta = rtsceres.evaluation_grid(12, 8)
    for k in (1, 4, 7):
        c = drv.zoom_camera(k)
        got = model.backproject(phi, theta, c.cu + 50, c.cv - 30, 10.0, tool=zoom_tool(k))
        np.testing.assert_allclose(got, drv.backproject(phi, theta, c.cu + 50, c.cv - 30, 10.0, zoom=k), atol=EXACT)
    # a simulator on the model offers the same zoom levels
    sim = ModelRTS(model)
    np.testing.assert_allclose(sim.backproject(0.4, 1.2, c4.cu + 10, c4.cv, 2.0, zoom=4), p, atol=EXACT)
    assert sim.zoom_camera(7).fu == pytest.approx(78000.0)


def test_record_extract_and_refine_every_zoom(zoom_driver, tmp_path):
    recs = zoom_mod.record_zooms(zoom_driver)
    assert sorted(recs) == list(range(1, 8)) and recs[5].zoom == 5
    assert recs[5].camera.fu == zoom_driver.zoom_camera(5).fu
    model = zoom_mod.extract_zooms(recs)
    phi, theta = rtsceres.evaluation_grid(12, 8)
    for k in range(1, 8):
        grid = rtsceres.record_grid(zoom_driver, phi, theta, zoom=k)
        calc = model.backproject(phi[:, None], theta[:, None], grid.pixels[None, :, 0], grid.pixels[None, :, 1],
                                 grid.cam_distance, tool=zoom_tool(k))
        assert np.abs(calc - grid.cam_points).max() <= EXACT, k
    np.testing.assert_array_equal(model.tools["cam"], model.tools["cam@zoom1"])
    result = zoom_mod.optimize_zooms(model, recs)
    assert result.termination == "CONVERGENCE" and result.final_cost < 1e-20
    # the zoom tools survive the model file
    path = tmp_path / "zooms.json"
    rtsceres.save_model(model, path)
    back = rtsceres.load_model(path)
    assert sorted(back.tools) == sorted(model.tools) and back.cameras["cam@zoom7"].fu == pytest.approx(78000.0)
    np.testing.assert_allclose(back.tools["cam@zoom6"], model.tools["cam@zoom6"], atol=ROUND_OFF)
    # recordings at a zoom level keep it in their files
    recs[3].save_csv(tmp_path / "z3.csv")
    recs[3].save_npz(tmp_path / "z3.npz")
    assert Recording.load_csv(tmp_path / "z3.csv").zoom == 3 and Recording.load_npz(tmp_path / "z3.npz").zoom == 3
    # wrong combinations
    with pytest.raises(ValueError, match="recorded at zoom 3"):
        zoom_mod.extract_zooms({2: recs[3]})
    with pytest.raises(ValueError, match="zoom level 2 does not exist; this instrument has levels 1 .. 1"):
        record(VirtualRTS.preset("ideal"), zoom=2)

    class NoZoom:  # a duck-typed instrument without zoom levels
        camera = zoom_driver.camera
        measure_edm = zoom_driver.measure_edm
        backproject = zoom_driver.backproject

    with pytest.raises(ValueError, match="no zoom levels"):
        record(NoZoom(), zoom=2)
    with pytest.raises(ValueError, match="zoom level 9 does not exist"):
        record(zoom_driver, zoom=9)


def test_zoom_constructor_validation():
    cam = rtsceres.CameraIntrinsics(fu=3000.0, fv=3000.0, cu=639.5, cv=479.5, width=1280, height=960)
    drv = VirtualRTS(zooms=[cam, (cam, rtsceres.Tx(1e-3))])
    assert drv.zoom_levels == 2 and drv.pose("cam@zoom2", 0, 0)[0, 3] == pytest.approx(1e-3)
    with pytest.raises(ValueError, match="zooms\\[0\\], not also as camera"):
        VirtualRTS(camera=cam, zooms=[cam])
    with pytest.raises(ValueError, match="given twice"):
        VirtualRTS(cam_pose0=np.eye(4), zooms=[(cam, np.eye(4))])
    with pytest.raises(ValueError, match="CameraIntrinsics"):
        VirtualRTS(zooms=[("1280x960", None)])
    with pytest.raises(ValueError, match="empty"):
        VirtualRTS(zooms=[])
    with pytest.raises(ValueError, match="levels must be an integer 1 .. 7"):
        VirtualRTS.preset("survey", zooms=9)
    assert zoom_mod.zoom_level("cam@zoom12") == 12 and zoom_mod.zoom_level("cam") is None
    with pytest.raises(ValueError, match="zoom level"):
        zoom_tool(0)
