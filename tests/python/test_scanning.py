"""Reflectorless scans of scene surfaces against closed forms (ray-plane distance), the model's own
inverse kinematics (aim) and a third-party PLY reader (trimesh)."""

import numpy as np
import pytest

import rtsceres
from conftest import EXACT
from test_kinematic_model import numpy_chain

trimesh = pytest.importorskip("trimesh")

#: A wall 100 m away, oblique to the line of sight (normal 40 deg off it).
WALL_CENTRE = np.array([35.0, 92.0, 8.0])
WALL_NORMAL = np.array([0.55, -1.0, 0.25]) / np.linalg.norm([0.55, -1.0, 0.25])


def wall_scene():
    a = np.cross(WALL_NORMAL, [0.0, 0.0, 1.0])
    a /= np.linalg.norm(a)
    b = np.cross(WALL_NORMAL, a)
    scene = rtsceres.Scene()
    scene.add_quad("wall", WALL_CENTRE - 30 * a - 20 * b, 60 * a, 40 * b, reflectivity=0.8)
    return scene, a, b


@pytest.fixture(scope="module")
def model():
    return rtsceres.VirtualRTS.preset("plt300").truth


def test_scan_points_lie_on_the_wall_and_match_the_ray_plane_distance(model):
    scene, a, b = wall_scene()
    rng = np.random.default_rng(3)
    targets = WALL_CENTRE + rng.uniform(-25, 25, (400, 1)) * a + rng.uniform(-15, 15, (400, 1)) * b
    aim = model.aim(targets)
    result = rtsceres.scan(model, aim.phi, aim.theta, scene)
    assert np.all(result.hit == 0) and result.names == ("wall",)
    o = model.edm_point(aim.phi, aim.theta, 0.0)
    d = model.edm_point(aim.phi, aim.theta, 1.0) - o
    d /= np.linalg.norm(d, axis=-1, keepdims=True)
    analytic = ((WALL_CENTRE - o) @ WALL_NORMAL) / (d @ WALL_NORMAL)
    np.testing.assert_allclose(result.distance, analytic, rtol=0, atol=EXACT)
    np.testing.assert_allclose((result.points - WALL_CENTRE) @ WALL_NORMAL, 0.0, rtol=0, atol=EXACT)
    # the inverse kinematics aimed the EDM at these very points
    np.testing.assert_allclose(result.distance, aim.distance, rtol=0, atol=EXACT)
    np.testing.assert_allclose(result.points, targets, rtol=0, atol=EXACT)
    np.testing.assert_allclose(result.intensity, 0.8 * np.abs(d @ WALL_NORMAL), rtol=1e-12)


def test_a_grid_scan_broadcasts_and_marks_what_it_misses(model):
    scene, _, _ = wall_scene()
    centre = model.aim(WALL_CENTRE)
    phi = centre.phi + np.linspace(-0.1, 0.1, 5)[:, None]
    theta = np.array([centre.theta, np.pi - 1.0])        # the second column looks away
    result = rtsceres.scan(model, phi, theta, scene)
    assert result.points.shape == (5, 2, 3) and result.distance.shape == (5, 2)
    assert np.all(result.valid[:, 0]) and not np.any(result.valid[:, 1])
    assert np.all(np.isnan(result.points[:, 1])) and np.all(np.isinf(result.distance[:, 1]))
    assert np.all(result.hit[:, 1] == -1) and np.all(result.intensity[:, 1] == 0)


def test_edm_noise_is_seeded_and_has_the_instruments_sigma(model):
    scene, _, _ = wall_scene()
    centre = model.aim(WALL_CENTRE)
    n = 20000
    phi, theta = np.full(n, centre.phi), np.full(n, centre.theta)
    noise = rtsceres.NoiseModel(distance_mm=2.0, distance_ppm=10.0, seed=5)
    exact = rtsceres.scan(model, phi, theta, scene)
    noisy = rtsceres.scan(model, phi, theta, scene, noise=noise)
    again = rtsceres.scan(model, phi, theta, scene, noise=noise)
    np.testing.assert_array_equal(noisy.distance, again.distance)
    sigma = 2e-3 + 10e-6 * exact.distance[0]
    # sample std of 20000 draws: relative standard error 0.5 %; 4 % is 8 of them
    assert abs(np.std(noisy.distance - exact.distance) / sigma - 1) < 0.04
    # the reported points sit on the commanded ray at the measured distance
    np.testing.assert_allclose(noisy.points, model.edm_point(phi, theta, noisy.distance), atol=1e-12)


def test_an_edm_reading_error_is_in_the_distance_and_not_in_the_point(model):
    # the instrument reports the reading of the true distance; the point stays on the wall
    scale_ppm, wavelength, c, s = 80.0, 1.5, 4e-4, -3e-4
    biased = model.copy()
    biased.edm = rtsceres.EdmError(scale_ppm=scale_ppm, cyclic_wavelength=wavelength, cyclic_cos=c, cyclic_sin=s)
    scene, _, _ = wall_scene()
    centre = model.aim(WALL_CENTRE)
    phi, theta = centre.phi + np.linspace(-0.1, 0.1, 9)[:, None], centre.theta + np.linspace(-0.05, 0.05, 7)
    result = rtsceres.scan(biased, phi, theta, scene)
    assert np.all(result.valid)
    # the EDM line from a numpy product chain: t + D z hits the wall plane at D
    poses = np.array([[numpy_chain(model, "edm", p, t) for t in theta] for p in phi[:, 0]])
    t, z = poses[..., :3, 3], poses[..., :3, 2]
    true = ((WALL_CENTRE - t) @ WALL_NORMAL) / (z @ WALL_NORMAL)
    reading = true + 1e-6 * scale_ppm * true + c * np.cos(2 * np.pi * true / wavelength) \
        + s * np.sin(2 * np.pi * true / wavelength)
    np.testing.assert_allclose(result.distance, reading, rtol=0, atol=EXACT)
    assert np.abs(reading - true).max() > 1e-3          # the error is far above the tolerance
    np.testing.assert_allclose(result.points, t + true[..., None] * z, rtol=0, atol=EXACT)
    np.testing.assert_allclose(result.points, biased.edm_point(phi, theta, result.distance), rtol=0, atol=EXACT)


def test_a_grid_gives_the_same_measurements_whichever_axis_steps_in_azimuth(model):
    # the rays are cast in packets along the azimuth axis of the grid, whichever axis that is
    scene, _, _ = wall_scene()
    centre = model.aim(WALL_CENTRE)
    phi, theta = centre.phi + np.linspace(-0.2, 0.2, 23), centre.theta + np.linspace(-0.1, 0.1, 19)
    rows = rtsceres.scan(model, phi[:, None], theta, scene)
    cols = rtsceres.scan(model, phi, theta[:, None], scene)
    flat = rtsceres.scan(model, np.repeat(phi, len(theta)), np.tile(theta, len(phi)), scene)
    assert 100 < rows.valid.sum() < rows.valid.size       # hits and misses, both placed
    for name in ("hit", "distance", "intensity", "points"):
        grid = getattr(rows, name)
        np.testing.assert_array_equal(np.swapaxes(getattr(cols, name), 0, 1), grid, err_msg=name)
        np.testing.assert_array_equal(getattr(flat, name).reshape(grid.shape), grid, err_msg=name)


def test_ply_reads_back_in_trimesh(model, tmp_path):
    scene, _, _ = wall_scene()
    centre = model.aim(WALL_CENTRE)
    phi = centre.phi + np.linspace(-0.1, 0.1, 7)[:, None]
    theta = centre.theta + np.linspace(-0.05, 0.05, 6)
    result = rtsceres.scan(model, phi, theta, scene)
    path = tmp_path / "scan.ply"
    result.save_ply(path)
    cloud = trimesh.load(path)
    np.testing.assert_array_equal(np.asarray(cloud.vertices), result.points.reshape(-1, 3))
    with pytest.raises(FileExistsError):
        result.save_ply(path)


def test_bad_input_says_what_is_wrong(model):
    scene, _, _ = wall_scene()
    with pytest.raises(ValueError, match="finite"):
        rtsceres.scan(model, np.nan, 1.0, scene)
    with pytest.raises(ValueError, match="vertex indices"):
        rtsceres.Scene().add_mesh("m", [[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0, 1, 3]])
    with pytest.raises(ValueError, match="not parallel"):
        rtsceres.Scene().add_quad("q", [0, 0, 0], [1, 0, 0], [2, 0, 0])
    with pytest.raises(ValueError, match="already has a surface"):
        scene.add_quad("wall", [0, 0, 0], [1, 0, 0], [0, 1, 0])


def test_a_mesh_file_written_by_trimesh_is_scanned_on_its_faces(model, tmp_path):
    # a 4 m box 20 m north, written as STL by trimesh, read back through Scene.add_mesh_file
    box = trimesh.creation.box(extents=(4.0, 4.0, 4.0))
    box.apply_translation((0.0, 20.0, 0.5))
    path = tmp_path / "box.stl"
    box.export(path)
    scene = rtsceres.Scene()
    scene.add_mesh_file("box", path, reflectivity=0.3)
    rng = np.random.default_rng(8)
    targets = np.stack([rng.uniform(-1.9, 1.9, 300), np.full(300, 18.0), rng.uniform(-1.4, 2.4, 300)], axis=-1)
    aim = model.aim(targets)
    result = rtsceres.scan(model, aim.phi, aim.theta, scene)
    assert np.all(result.hit == 0)
    np.testing.assert_allclose(result.points[:, 1], 18.0, rtol=0, atol=EXACT)   # the face y = 18 m
    np.testing.assert_allclose(result.points, targets, rtol=0, atol=EXACT)
    with pytest.raises(FileNotFoundError):
        scene.add_mesh_file("none", tmp_path / "missing.obj")


def test_casts_from_several_threads_at_once_agree(model):
    from concurrent.futures import ThreadPoolExecutor

    scene, _, _ = wall_scene()
    centre = model.aim(WALL_CENTRE)
    phi = centre.phi + np.linspace(-0.1, 0.1, 200)[:, None]
    theta = centre.theta + np.linspace(-0.05, 0.05, 100)
    reference = rtsceres.scan(model, phi, theta, scene)
    with ThreadPoolExecutor(4) as pool:
        results = list(pool.map(lambda _: rtsceres.scan(model, phi, theta, scene, threads=1), range(8)))
    for r in results:
        np.testing.assert_array_equal(r.distance, reference.distance)
        np.testing.assert_array_equal(r.hit, reference.hit)
