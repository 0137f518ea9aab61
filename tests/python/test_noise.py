"""The noise models (rtsceres.common.noise) as the simulators apply them (rtsceres.instrument.api): the
requested standard deviations, shared pointing errors, reproducible seeds, explicit units,
a + b ppm, quantisation, gross errors, and their validation."""

import math

import numpy as np
import pytest

from rtsceres import GaussianNoise, NoiseModel, VirtualRTS
from rtsceres.calibration.acquisition import record
from conftest import ARCSEC, MGON, N_SAMPLES, ROUND_OFF, STD_RTOL, TRUTH_TOL

pi = math.pi


def test_noise_has_the_requested_std():
    noise = GaussianNoise(angle=2e-4, distance=3e-3, pixel=0.7, seed=11)
    drv = VirtualRTS.preset("ideal", noise=noise)
    # theta = pi/2, phi = 0: x = sin(dphi) cos(dtheta), z = -sin(dtheta) for d = 1 (+ distance noise)
    p = drv.measure_edm(np.zeros(N_SAMPLES), pi / 2, 1.0)
    dist = np.linalg.norm(p, axis=-1)
    dphi = np.arctan2(p[:, 0], p[:, 1])
    dtheta = np.arccos(p[:, 2] / dist) - pi / 2
    for sample, std in ((dphi, noise.angle), (dtheta, noise.angle), (dist - 1.0, noise.distance)):
        assert abs(np.mean(sample)) < 5 * std / math.sqrt(N_SAMPLES)
        assert abs(np.std(sample, ddof=1) / std - 1) < STD_RTOL
    # pixel noise: at phi = theta = 0 the camera frame is the reference frame; project back
    pix = drv.with_noise(GaussianNoise(pixel=0.7, seed=3))
    c = pix.camera
    q = pix.backproject(0.0, 0.0, np.full(N_SAMPLES, c.cu), c.cv, 1.0)
    u = c.fu * q[:, 0] / q[:, 2] + c.skew * q[:, 1] / q[:, 2] + c.cu
    v = c.fv * q[:, 1] / q[:, 2] + c.cv
    for sample in (u - c.cu, v - c.cv):
        assert abs(np.std(sample, ddof=1) / 0.7 - 1) < STD_RTOL
    # angle and distance noise are independent of each other
    assert abs(np.corrcoef(dphi, dtheta)[0, 1]) < 5 / math.sqrt(N_SAMPLES)


def test_noise_is_reproducible():
    noise = GaussianNoise(angle=1e-4, distance=1e-3, pixel=0.5, seed=42)
    phi, theta = np.linspace(0, 6, 50), np.linspace(0.2, 2.0, 50)
    a = VirtualRTS.random(1, noise=noise)
    b = VirtualRTS.random(1).with_noise(noise)
    for drv in (a, b):
        drv.reset_noise()
    ea, eb = a.measure_edm(phi, theta, 2.0), b.measure_edm(phi, theta, 2.0)
    np.testing.assert_array_equal(ea, eb)
    np.testing.assert_array_equal(
        a.backproject(phi, theta, 10.0, 20.0, 1.0), b.backproject(phi, theta, 10.0, 20.0, 1.0)
    )
    a.reset_noise()
    np.testing.assert_array_equal(a.measure_edm(phi, theta, 2.0), ea)
    c = VirtualRTS.random(1, noise=GaussianNoise(angle=1e-4, distance=1e-3, pixel=0.5, seed=43))
    assert not np.array_equal(c.measure_edm(phi, theta, 2.0), ea)
    # noise-free driver: exact and repeatable; with_noise leaves the original untouched
    clean = VirtualRTS.random(1)
    np.testing.assert_array_equal(clean.measure_edm(phi, theta, 2.0), clean.measure_edm(phi, theta, 2.0))
    np.testing.assert_allclose(
        clean.measure_edm(phi, theta, 2.0), clean.truth.edm_point(phi, theta, 2.0), atol=TRUTH_TOL
    )
    assert clean.noise is None and b.noise == noise


def test_pointing_noise_is_shared_by_the_distances_of_one_pointing():
    drv = VirtualRTS.preset("ideal", noise=GaussianNoise(angle=1e-3, seed=0))
    p = drv.measure_edm(np.zeros((100, 1)), np.full((100, 1), pi / 2), [1.0, 2.0])
    assert p.shape == (100, 2, 3)
    np.testing.assert_allclose(p[:, 1], 2 * p[:, 0], atol=ROUND_OFF)  # same ray, ideal EDM at the origin
    assert np.std(p[:, 0, 0]) > 1e-4  # but the rays differ between pointings


def test_gaussian_noise_validation():
    for kw in (dict(angle=-1.0), dict(distance=float("nan")), dict(pixel="x"), dict(seed=-1), dict(seed=1.5)):
        with pytest.raises(ValueError):
            GaussianNoise(**kw)
    for kw, value in ((dict(angle=-1.0), "-1.0"), (dict(distance=float("nan")), "nan"), (dict(pixel="x"), "'x'"),
                      (dict(pixel=True), "True")):
        name = next(iter(kw))
        with pytest.raises(ValueError, match=f"^GaussianNoise.{name} must be a finite, non-negative standard "
                                             f"deviation, got {value}$"):
            GaussianNoise(**kw)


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
        (dict(pixel=-1.0), "NoiseModel.pixel must be a finite, non-negative number, got -1.0"),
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


def test_camera_quantum_rounds_the_camera_points_alone():
    q = 1e-4
    same = NoiseModel(quantum=q)
    full = NoiseModel(quantum=q, camera_quantum=0.0)
    coarse = NoiseModel(quantum=q, camera_quantum_mm=1.0)
    assert (same.camera_quantum, full.camera_quantum, coarse.camera_quantum) == (q, 0.0, 1e-3)
    assert same != full and "camera_quantum=0 mm" in repr(full) and "camera_quantum" not in repr(same)
    # replace keeps "like quantum" when it was not given, and a given camera quantum when it was
    assert same.replace(quantum=2e-4).camera_quantum == 2e-4
    assert full.replace(quantum=2e-4).camera_quantum == 0.0
    assert NoiseModel(camera_quantum=0.0).is_zero and not NoiseModel(camera_quantum=1e-4).is_zero

    phi, theta = np.linspace(0.1, 6.0, 40), np.linspace(0.3, 2.8, 40)
    for noise, edm_q, cam_q in ((same, q, q), (full, q, 0.0), (coarse, q, 1e-3)):
        rts = VirtualRTS.preset("survey", noise=noise)
        edm = rts.measure_edm(phi, theta, 1.7)
        cam = rts.backproject(phi, theta, rts.camera.cu + 123.4, rts.camera.cv, 1.3)

        def on_lattice(points, quantum):
            return bool(np.all(np.abs(points / quantum - np.round(points / quantum)) < 1e-6))

        assert on_lattice(edm, edm_q)
        if cam_q:
            assert on_lattice(cam, cam_q)
        else:  # full precision: no lattice of 1 um or coarser holds them
            assert not on_lattice(cam, 1e-6)
