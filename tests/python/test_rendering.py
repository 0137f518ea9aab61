"""Rendered images checked by software no one here wrote (OpenCV's chessboard detector and PNG
reader, scipy's interpolation) and by closed forms (ray-plane distance, the model's projection)."""

import numpy as np
import pytest

import rtsceres
from conftest import EXACT

cv2 = pytest.importorskip("cv2")

#: OpenCV's sub-pixel corners against the model's projection of the true corners: the accuracy a
#: target-detection developer needs of a simulator (measured: 0.08 px worst of 48 corners, the
#: scatter of cornerSubPix itself on ~20 px squares).
CORNER_TOLERANCE_PX = 0.1
#: The mean of the 48 errors: a rendering that shifted edges (e.g. a sub-pixel sample pattern whose
#: centroid is off the pixel centre, 0.08 px with 16 R2 samples) fails; measured 0.003 px.
CORNER_BIAS_PX = 0.02

#: A 640 x 480 camera with skew, so the test covers a non-trivial K.
CAMERA = rtsceres.CameraIntrinsics(fu=820.0, fv=800.0, cu=317.3, cv=243.8, skew=1.5, width=640, height=480)


@pytest.fixture(scope="module")
def model():
    m = rtsceres.VirtualRTS.preset("plt300").truth
    m.cameras = {"cam": CAMERA}
    return m


def board_scene(columns=9, rows=7, square=0.25):
    """A checkerboard 8 m north, turned 35 deg about the vertical and tilted 20 deg back."""
    yaw, tilt = np.radians(35.0), np.radians(20.0)
    right = np.array([np.cos(yaw), -np.sin(yaw), 0.0])
    facing = np.array([np.sin(yaw), np.cos(yaw), 0.0])
    down = np.cos(tilt) * np.array([0.0, 0.0, -1.0]) + np.sin(tilt) * facing
    centre = np.array([0.5, 8.0, 1.8])
    u_edge, v_edge = columns * square * right, rows * square * down
    origin = centre - u_edge / 2 - v_edge / 2
    scene = rtsceres.Scene()
    board = rtsceres.Checkerboard(columns, rows)
    scene.add_quad("board", origin, u_edge, v_edge, texture=board)
    st = board.inner_corners()
    corners = origin + st[:, :1] * u_edge + st[:, 1:] * v_edge
    return scene, board, corners, centre, np.cross(u_edge, v_edge) / np.linalg.norm(np.cross(u_edge, v_edge))


def test_opencv_finds_the_checkerboard_corners_where_the_model_projects_them(model):
    scene, board, corners, centre, _ = board_scene()
    # off-centre in the image, so the board is seen obliquely and away from the principal point
    aim = model.aim_pixel(centre, u=230.0, v=300.0)
    result = rtsceres.render(model, aim.phi, aim.theta, scene, samples=16, background=1.0)
    found, detected = cv2.findChessboardCorners(result.to_uint(8), board.pattern_size)
    assert found
    criteria = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 100, 1e-4)
    # refined on the unquantised image (cornerSubPix takes float32)
    image = result.image.astype(np.float32)
    detected = cv2.cornerSubPix(image, detected, (8, 8), (-1, -1), criteria).reshape(-1, 2)
    p = model.project(aim.phi, aim.theta, corners)
    expected = np.stack([p.u, p.v], axis=-1)
    gaps = np.linalg.norm(detected[:, None, :] - expected[None, :, :], axis=-1)
    nearest = gaps.argmin(axis=1)
    assert sorted(nearest) == list(range(len(corners)))      # one detection per corner
    errors = detected - expected[nearest]
    assert np.linalg.norm(errors, axis=1).max() < CORNER_TOLERANCE_PX
    assert np.linalg.norm(errors.mean(axis=0)) < CORNER_BIAS_PX


def test_depth_and_distance_are_exact_on_the_board(model):
    scene, _, _, centre, normal = board_scene()
    aim = model.aim_pixel(centre)
    result = rtsceres.render(model, aim.phi, aim.theta, scene)
    hit = result.hit == 0
    assert hit.sum() > 1000 and np.all(result.hit[~hit] == -1)
    v, u = np.nonzero(hit)
    points = model.backproject(aim.phi, aim.theta, u.astype(float), v.astype(float), result.distance[hit])
    np.testing.assert_allclose((points - centre) @ normal, 0.0, rtol=0, atol=EXACT)
    p = model.project(aim.phi, aim.theta, points)
    np.testing.assert_allclose(p.depth, result.depth[hit], rtol=0, atol=EXACT)
    assert np.all(np.isinf(result.distance[~hit])) and np.all(np.isinf(result.depth[~hit]))


def test_supersampling_gives_the_covered_fraction_of_a_pixel(model):
    # a white half-plane whose edge runs through the pixel grid at a known place
    aim = model.aim_pixel([0.0, 10.0, 1.6])
    pose = model.tool_pose("cam", aim.phi, aim.theta)
    origin_px = model.backproject(aim.phi, aim.theta, 100.3, -50.0, 10.0)
    along = model.backproject(aim.phi, aim.theta, 100.3, 600.0, 10.0) - origin_px
    side = pose[:3, 0] * 50.0
    scene = rtsceres.Scene()
    scene.add_quad("half", origin_px, along, side)
    result = rtsceres.render(model, aim.phi, aim.theta, scene, samples=64, size=(110, 250))
    # the edge is the line u = 100.3 (near-vertical after the model's small rotations): pixel 100
    # covers [99.5, 100.5], of which 0.2 lies right of the edge
    row = result.image[240]
    assert row[98] == 0.0 and row[102] == 1.0
    assert abs(row[100] - 0.2) < 1 / 16      # an 8 x 8 grid of samples: coverage in steps of 1/8


def test_png_reads_back_in_opencv_at_8_and_16_bits(model, tmp_path):
    scene, _, _, centre, _ = board_scene()
    aim = model.aim_pixel(centre)
    result = rtsceres.render(model, aim.phi, aim.theta, scene, samples=2, background=0.3)
    for bits in (8, 16):
        path = tmp_path / f"img{bits}.png"
        result.save_png(path, bits=bits)
        back = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
        np.testing.assert_array_equal(back, result.to_uint(bits))
    with pytest.raises(FileExistsError):
        result.save_png(tmp_path / "img8.png")


def test_image_textures_are_bilinear_like_scipy():
    ndimage = pytest.importorskip("scipy.ndimage")
    rng = np.random.default_rng(1)
    image = rng.uniform(0.0, 1.0, (13, 17))
    texture = rtsceres.ImageTexture(image)
    s, t = rng.uniform(0.04, 0.96, 500), rng.uniform(0.04, 0.96, 500)   # inside the texel centres
    expected = ndimage.map_coordinates(image, [t * 13 - 0.5, s * 17 - 0.5], order=1)
    np.testing.assert_allclose(texture.lookup(s, t), expected, atol=1e-12)


def test_sensor_noise_is_seeded_with_shot_and_read_variance(model):
    scene = rtsceres.Scene()
    scene.add_quad("grey", [-50, 20, -50], [100, 0, 0], [0, 0, 100], albedo=0.4)
    aim = model.aim_pixel([0.0, 20.0, 1.6])
    noise = rtsceres.SensorNoise(full_well=2000.0, read_noise=10.0, seed=4)
    a = rtsceres.render(model, aim.phi, aim.theta, scene, noise=noise)
    b = rtsceres.render(model, aim.phi, aim.theta, scene, noise=noise)
    np.testing.assert_array_equal(a.image, b.image)
    expected_var = (0.4 * 2000.0 + 10.0 ** 2) / 2000.0 ** 2   # Poisson + Gaussian, in grey levels
    # 307200 pixels: the sample variance's relative standard error is 0.26 %; 2 % is ~8 of them
    assert abs(a.image.var() / expected_var - 1) < 0.02
    assert abs(a.image.mean() - 0.4) < 1e-3


def test_bad_input_says_what_is_wrong(model):
    scene, _, _, _, _ = board_scene()
    with pytest.raises(ValueError, match="samples"):
        rtsceres.render(model, 0.0, 1.5, scene, samples=0)
    with pytest.raises(ValueError, match="no camera"):
        rtsceres.render(model, 0.0, 1.5, scene, tool="nope")
    with pytest.raises(ValueError, match="finite"):
        rtsceres.render(model, float("nan"), 1.5, scene)
    with pytest.raises(ValueError, match="bits"):
        rtsceres.render(model, 0.0, 1.5, scene, size=(4, 3)).to_uint(12)
    with pytest.raises(ValueError, match="grey levels"):
        rtsceres.ImageTexture(np.full((2, 2), 2.0))
