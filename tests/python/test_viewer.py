"""The live view without a browser: the server's observer hook, the snapshots, the link poses the
page is sent, the panel's text, the session-log and viewer options of ``rtsceres serve`` and
``rtsceres view`` (the page itself: test_viewer_browser.py)."""

import math
import os
import signal
import socket
import subprocess
import sys
import time
import urllib.request

import numpy as np
import pytest

import rtsceres

from conftest import child_env
from rtsceres.files.link_poses import link_poses, wxyz
from rtsceres.files.urdf import joint_origins
from rtsceres.geocom.server import GeoComServer

pytest.importorskip("viser", reason="the live view needs viser (pip install .[view])")
from rtsceres.viewer import LiveView, RequestLog  # noqa: E402
from rtsceres.viewer.panel import status_text  # noqa: E402
from rtsceres.viewer.scene_view import texture_image  # noqa: E402

#: Products of a few 4x4 rigid transforms of ~1 m: a few ulps.
ROUND_OFF = 1e-12
#: viser keeps point clouds as float16: relative spacing 2^-10 = 1e-3, so 2.2e-3 m at the trail's
#: ~4.4 m; 4e-3 m keeps a margin and still tells the two points (0.5 m apart) from each other.
FLOAT16_TOL = 4e-3
#: Seconds a background step (a view frame, a server start) may take on a loaded machine.
WAIT = 30.0


def wait_for(condition, what, timeout=WAIT):
    deadline = time.monotonic() + timeout
    while not condition():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout} s waiting for {what}")
        time.sleep(0.05)


def request(port, *lines):
    with socket.create_connection(("127.0.0.1", port), timeout=10) as s:
        f = s.makefile("rwb")
        replies = []
        for line in lines:
            f.write(line.encode() + b"\r\n")
            f.flush()
            replies.append(f.readline().decode().strip())
        return replies


def quaternion_matrix(q):
    w, x, y, z = q
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def test_quaternions_of_rotations_round_trip():
    rng = np.random.default_rng(1)
    for _ in range(200):
        q = rng.normal(size=4)
        q /= np.linalg.norm(q)
        R = quaternion_matrix(q)
        p = wxyz(R)
        assert p[0] >= 0 and abs(np.linalg.norm(p) - 1) < ROUND_OFF
        np.testing.assert_allclose(quaternion_matrix(p), R, atol=ROUND_OFF)
    # The branches where w is small (half turns) too.
    for axis in np.eye(3):
        R = 2 * np.outer(axis, axis) - np.eye(3)
        np.testing.assert_allclose(quaternion_matrix(wxyz(R)), R, atol=ROUND_OFF)


@pytest.mark.parametrize("preset", ["plt300", "survey"])
def test_the_links_sit_where_the_model_puts_its_tools(preset):
    model = rtsceres.VirtualRTS.preset(preset).truth
    origins = joint_origins(model)
    for phi, theta in [(0.0, 0.5 * math.pi), (1.3, 1.1), (4.0, 4.5)]:
        poses = link_poses(origins, phi, theta)
        for tool in model.tools:
            np.testing.assert_allclose(poses[tool], np.asarray(model.tool_pose(tool, phi, theta)), atol=ROUND_OFF)


def test_a_server_tells_its_observers_every_request_and_a_failing_one_harms_nobody():
    seen = RequestLog(size=3)

    def broken(request, reply):
        raise RuntimeError("an observer's own fault")

    with GeoComServer(rtsceres.VirtualRTS.preset("plt300"), port=0) as server:
        server.observers.extend([broken, seen])
        replies = request(server.port, "%R1Q,5003:", "%R1Q,9027:0.5,1.5,0,0,0", "%R1Q,2107:1", "%R1Q,5004:")
    assert seen.count == 4
    lines = seen.lines()
    assert len(lines) == 3  # bounded: the oldest went
    assert lines[0] == f"%R1Q,5004: -> {replies[3]}" and lines[2] == f"%R1Q,9027:0.5,1.5,0,0,0 -> {replies[1]}"


def test_a_view_of_a_server_follows_its_clients_off_the_request_path():
    scene = rtsceres.Scene()
    scene.add_quad("wall", (-2, 6, 2), (4, 0, 0), (0, 0, -4), texture=rtsceres.Checkerboard(4, 4))
    scene.add_prism("runner", lambda t: (1.0 + 0.1 * t, 5.0, 0.0), 0.06)
    rts = rtsceres.VirtualRTS.preset("plt300", scene=scene)
    with GeoComServer(rts, port=0) as server, LiveView.for_server(server, port=0, rate=50.0) as view:
        assert view.url.startswith("http://127.0.0.1:")
        request(server.port, "%R1Q,9027:0.7,1.2,0,0,0")
        phi, theta = server.instrument.controls
        expected = link_poses(joint_origins(rts.truth), phi, theta)["telescope"]

        def shown():
            return np.allclose(view.body.shown_pose("telescope"), expected, atol=1e-6)
        wait_for(shown, "the telescope at the served pointing")
        wait_for(lambda: "0.700000 rad" in view.panel.status.content, "the panel's angles")
        assert "0.700000 rad" in view.panel.status.content and "1.200000 rad" in view.panel.status.content
        assert "%R1Q,9027:0.7,1.2,0,0,0 -> %R1P,0,0:0" in view.panel.requests.content
        np.testing.assert_allclose(view.scene_view.moving["runner"].position, (1.0, 5.0, 0.0))  # clock at 0
        frames = view.frames
        wait_for(lambda: view.frames > frames + 3, "more frames")


def test_a_view_of_a_virtual_instrument_follows_its_own_pointing():
    rts = rtsceres.VirtualRTS.preset("plt300")
    with LiveView(rts, port=0) as view:
        rts.turn_to(2.0, 1.0)
        phi, theta = rts.pointing
        expected = link_poses(joint_origins(rts.truth), phi, theta)["alidade"]
        wait_for(lambda: np.allclose(view.body.shown_pose("alidade"), expected, atol=1e-9),
                 "the alidade at the instrument's pointing")
        # The tools hang on the telescope: the page puts the EDM link where the model puts its tool.
        np.testing.assert_allclose(view.body.shown_pose("edm"), np.asarray(rts.truth.tool_pose("edm", phi, theta)),
                                   atol=1e-9)
        view.show(0.25, 1.5, distance=3.0)
        edm = link_poses(joint_origins(rts.truth), 0.25, 1.5)["edm"]
        wait_for(lambda: np.allclose(view.point.position, edm[:3, 3] + 3.0 * edm[:3, 2], atol=1e-6),
                 "the measured point 3 m along the beam")


def test_the_status_names_angles_in_radians_and_gon_and_the_lock():
    from rtsceres.viewer.state import ViewState

    text = status_text(ViewState(math.pi / 2, math.pi, time=1.5, lock=1, distance=12.25, requests=7))
    assert "1.570796 rad = 100.0000 gon" in text and "3.141593 rad = 200.0000 gon" in text
    assert "1.500 s" in text and "locked" in text and "12.2500 m" in text and "**requests** 7" in text


def test_a_texture_is_sampled_with_row_zero_at_the_quads_origin():
    tex = rtsceres.Checkerboard(2, 2)
    surface = rtsceres.Surface.quad("q", (0, 0, 0), (1, 0, 0), (0, 0, -1), texture=tex, albedo=0.5)
    img = texture_image(surface)
    h, w, _ = img.shape
    s, t = (np.arange(w) + 0.5) / w, (np.arange(h) + 0.5) / h
    expected = np.round(255 * 0.5 * tex.lookup_rgb(*np.meshgrid(s, t)))
    np.testing.assert_array_equal(img, expected)
    assert img[0, 0, 0] != img[0, -1, 0]  # a checkerboard: the check can fail


def _rtsceres(*args, **kw):
    # the rtsceres this test imports (the installed package in CI, the source tree in development)
    return subprocess.Popen([sys.executable, "-m", "rtsceres", *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, env=child_env(), **kw)


def _line_with(proc, prefix, timeout=WAIT):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        line = proc.stdout.readline()
        if not line:
            break
        if line.startswith(prefix):
            return line.strip()
    proc.kill()
    raise AssertionError(f"no line starting {prefix!r}; stderr: {proc.stderr.read()[-2000:]}")


def test_serve_with_viewer_and_log_serves_the_page_and_writes_the_session(tmp_path):
    pytest.importorskip("rosbags", reason="--log needs rosbags and mcap (pip install .[mcap])")
    log = tmp_path / "run.mcap"
    proc = _rtsceres("serve", "--preset", "plt300", "--tcp", "127.0.0.1:0", "--viewer", "127.0.0.1:0",
                     "--log", str(log))
    try:
        _line_with(proc, "logging the session")
        url = _line_with(proc, "live view at ").split()[-1]
        address = _line_with(proc, "serving ").split(" at ")[1].split()[0]
        port = int(address.rsplit(":", 1)[1])
        with urllib.request.urlopen(url, timeout=WAIT) as page:
            assert page.status == 200 and b"<html" in page.read(4096).lower()
        request(port, "%R1Q,9027:0.3,1.4,0,0,0", "%R1Q,2107:1")
        assert not log.exists()  # written atomically, when the server stops
        proc.send_signal(signal.SIGTERM)
        out, err = proc.communicate(timeout=WAIT)
        assert proc.returncode == 0, err
        assert "stopped after 2 requests" in out
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    from rtsceres.files.mcap_reader import by_topic, read_mcap

    topics = by_topic(read_mcap(log))
    assert [m.message.data.split(" -> ")[0] for m in topics["/geocom"]] == ["%R1Q,9027:0.3,1.4,0,0,0", "%R1Q,2107:1"]
    np.testing.assert_allclose(topics["/joint_states"][0].message.position, [0.3, 1.4], atol=1e-12)


def test_view_serves_a_model_in_its_scene_until_stopped(tmp_path):
    model = tmp_path / "model.json"
    rtsceres.save_model(rtsceres.VirtualRTS.preset("plt300").truth, str(model))
    scene = tmp_path / "scene.json"
    scene.write_text('{"targets": [{"name": "rover", "t": [0.0, 10.0], "xyz": [[0, 20, 0], [40, 60, 0]], '
                     '"kind": "prism"}], "surfaces": [{"name": "board", "quad": {"origin": [-1.1, 8.0, 2.7], '
                     '"u_edge": [2.25, 0, 0], "v_edge": [0, 0, -1.75]}, "texture": {"checkerboard": '
                     '{"columns": 9, "rows": 7}}}]}')
    proc = _rtsceres("view", str(model), "--scene", str(scene), "--at", "127.0.0.1:0")
    try:
        url = _line_with(proc, "live view of model.json at ").split(" at ")[1].split()[0]
        with urllib.request.urlopen(url, timeout=WAIT) as page:
            assert page.status == 200 and b"<html" in page.read(4096).lower()
        proc.send_signal(signal.SIGTERM)
        out, err = proc.communicate(timeout=WAIT)
        assert proc.returncode == 0 and "stopped the live view" in out, err
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


def test_view_refuses_a_bad_address_with_a_clear_error():
    proc = _rtsceres("view", "--at", "localhost")
    out, err = proc.communicate(timeout=WAIT)
    assert proc.returncode == 2 and "--at" in err and "HOST:PORT" in err


def test_moving_prisms_the_trail_the_lock_and_the_camera_image_follow_what_a_program_shows():
    from rtsceres.scene.png import encode_png
    from rtsceres.viewer.live_view import _FREE_COLOR, _LOCKED_COLOR

    scene = rtsceres.Scene()
    scene.add_prism("runner", lambda t: (1.0 + 0.1 * t, 5.0, 0.0), 0.06)
    rts = rtsceres.VirtualRTS.preset("plt300", scene=scene)
    picture = (np.arange(48 * 64).reshape(48, 64) % 251).astype(np.uint8)
    with LiveView(rts, port=0, rate=50.0) as view:
        view.show(0.1, 1.5, time=5.0, lock=1, distance=4.0, image_png=encode_png(picture))
        wait_for(lambda: np.allclose(view.scene_view.moving["runner"].position, (1.5, 5.0, 0.0)),
                 "the prism where its trajectory puts it at t = 5 s")
        wait_for(lambda: view.image is not None, "the camera image")
        np.testing.assert_array_equal(view.image, np.repeat(picture[..., None], 3, axis=2))
        view.show(0.2, 1.5, time=6.0, lock=0, distance=4.5)
        wait_for(lambda: len(view.trail.points) == 2, "two points in the trail")
        poses = [link_poses(joint_origins(rts.truth), phi, 1.5)["edm"] for phi in (0.1, 0.2)]
        expected = [T[:3, 3] + d * T[:3, 2] for T, d in zip(poses, (4.0, 4.5))]
        np.testing.assert_allclose(view.trail.points, expected, atol=FLOAT16_TOL, rtol=0)
        np.testing.assert_array_equal(view.trail.colors, [_LOCKED_COLOR, _FREE_COLOR])
        wait_for(lambda: "predicting" not in view.panel.status.content and "lost" in view.panel.status.content,
                 "the lock state in the panel")
