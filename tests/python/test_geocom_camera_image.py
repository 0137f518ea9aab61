"""CAM_TakeImage renders the scene's surfaces from the served camera: geocompy takes the picture,
OpenCV reads the file back and finds the board's corners where the model projects them."""

import os

import numpy as np
import pytest

import rtsceres
from rtsceres.geocom import GeoComServer

cv2 = pytest.importorskip("cv2")
pytest.importorskip("geocompy")
from geocompy.communication import open_socket  # noqa: E402
from geocompy.geo import GeoCom  # noqa: E402
from geocompy.geo.gctypes import GeoComCode  # noqa: E402

#: OpenCV's sub-pixel corners in the server's 8-bit, 4-samples-per-pixel image against the model's
#: projection of the true corners at the served pointing: the scatter of cornerSubPix on 2 x 2
#: supersampled, 8-bit edges (measured 0.11 px worst of 48 corners).
CORNER_TOLERANCE_PX = 0.15
#: Their mean (measured 0.005 px): an image taken at another pointing (1e-4 rad: 0.08 px) or with
#: a shifted pixel convention fails.
CORNER_BIAS_PX = 0.02

CAMERA = rtsceres.CameraIntrinsics(fu=820.0, fv=820.0, cu=317.3, cv=243.8, skew=0.0, width=640, height=480)
YAW, TILT = np.radians(35.0), np.radians(20.0)
U_EDGE = 2.25 * np.array([np.cos(YAW), -np.sin(YAW), 0.0])
V_EDGE = 1.75 * (np.cos(TILT) * np.array([0.0, 0.0, -1.0]) + np.sin(TILT) * np.array([np.sin(YAW), np.cos(YAW), 0.0]))
ORIGIN = np.array([0.5, 8.0, 1.8]) - U_EDGE / 2 - V_EDGE / 2


def test_take_image_stores_the_rendered_scene_in_the_output_directory(tmp_path):
    board = rtsceres.Checkerboard(9, 7)
    scene = rtsceres.Scene()
    scene.add_quad("board", ORIGIN, U_EDGE, V_EDGE, texture=board)
    scene.add_quad("wall", (-3.0, 9.5, 4.0), (6.0, 0.0, 0.0), (0.0, 0.0, -5.0))   # the board's light border
    rts = rtsceres.VirtualRTS(camera=CAMERA)
    model = rts.truth
    aim = model.aim_pixel(ORIGIN + U_EDGE / 2 + V_EDGE / 2, u=230.0, v=300.0)
    with GeoComServer(rts, port=0, scene=scene, output_dir=tmp_path) as server:
        with open_socket("127.0.0.1", server.port, "tcp", timeout=30) as conn:
            tps = GeoCom(conn)
            assert tps.aut.turn_to(aim.phi, aim.theta).error == GeoComCode.OK
            assert tps.cam.set_actual_image_name("board", 3).error == GeoComCode.OK
            assert tps.cam.take_image().error == GeoComCode.OK
        phi, theta = server.instrument.phi, server.instrument.theta   # where the motors went
    assert os.listdir(tmp_path) == ["board_3.png"]
    assert (tmp_path / "board_3.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"   # a PNG, whatever its name
    image = cv2.imread(str(tmp_path / "board_3.png"), cv2.IMREAD_UNCHANGED)
    assert image.dtype == np.uint8 and image.shape == (CAMERA.height, CAMERA.width)
    found, detected = cv2.findChessboardCorners(image, board.pattern_size)
    assert found
    criteria = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 100, 1e-4)
    detected = cv2.cornerSubPix(image.astype(np.float32) / 255.0, detected, (8, 8), (-1, -1), criteria).reshape(-1, 2)
    st = board.inner_corners()
    p = model.project(phi, theta, ORIGIN + st[:, :1] * U_EDGE + st[:, 1:] * V_EDGE)
    expected = np.stack([p.u, p.v], axis=-1)
    nearest = np.linalg.norm(detected[:, None] - expected[None], axis=-1).argmin(axis=1)
    assert sorted(nearest) == list(range(len(expected)))
    errors = detected - expected[nearest]
    assert np.linalg.norm(errors, axis=1).max() < CORNER_TOLERANCE_PX
    assert np.linalg.norm(errors.mean(axis=0)) < CORNER_BIAS_PX
