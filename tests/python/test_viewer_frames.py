"""What the live view's frames send: a joint only when it moved beyond the display tolerance or
came to rest (then exactly), nothing at all while nothing changes (messages counted in viser's
outgoing buffer, not time), a turning served instrument in the page's next frames, the joint
quaternions against the matrix path, and the frame pacing of the CPU budget."""

import math
import time

import numpy as np
import pytest

import rtsceres

from rtsceres.files.link_poses import link_poses, rz
from rtsceres.files.urdf import joint_origins
from rtsceres.geocom.server import GeoComServer

pytest.importorskip("viser", reason="the live view needs viser (pip install .[view])")
from rtsceres.viewer import LiveView  # noqa: E402
from rtsceres.viewer.body_view import joint_quaternion  # noqa: E402
from rtsceres.viewer.live_view import CPU_BUDGET, DISPLAY_TOLERANCE, MIN_RATE, frame_period  # noqa: E402
from test_viewer import quaternion_matrix, request, wait_for  # noqa: E402

#: Products of a few 4x4 rigid transforms of ~1 m: a few ulps.
ROUND_OFF = 1e-12
#: A rate that never fires during a test: its frames are the test's own calls of update().
MANUAL = 0.01


def messages(view) -> int:
    """Messages the view has queued for the page so far (viser's broadcast buffer counts them)."""
    return view.server._websock_server.get_message_buffer().message_counter


def shown_angle(view, joint_link, origin):
    """The joint angle the page shows: Rz(angle) = origin^-1 (the link's node pose)."""
    node = view.body.links[joint_link]
    R = origin[:3, :3].T @ quaternion_matrix(np.asarray(node.wxyz, dtype=float))
    return math.atan2(R[1, 0], R[0, 0])


@pytest.mark.parametrize("preset", ["plt300", "survey"])
def test_the_joint_quaternions_are_the_joint_poses_rotations(preset):
    origins = joint_origins(rtsceres.VirtualRTS.preset(preset).truth)
    from rtsceres.files.link_poses import wxyz

    for joint in ("phi", "theta"):
        q0 = tuple(wxyz(origins[joint][:3, :3]))
        for angle in np.linspace(-7.0, 7.0, 29):
            q = joint_quaternion(q0, angle)
            assert q[0] >= 0 and abs(np.linalg.norm(q) - 1) < ROUND_OFF
            np.testing.assert_allclose(quaternion_matrix(q), (origins[joint] @ rz(angle))[:3, :3], atol=ROUND_OFF)


def test_the_frame_period_keeps_the_budget_between_the_rate_and_the_least_rate():
    assert frame_period(0.0, 30.0) == pytest.approx(1.0 / 30.0)
    assert frame_period(1e-4, 30.0) == pytest.approx(1.0 / 30.0)          # cheap frames: the rate
    assert frame_period(1e-3, 30.0, budget=0.02) == pytest.approx(0.05)    # 1 ms a frame at 2 %: 20 a second
    assert frame_period(10.0, 30.0) == pytest.approx(1.0 / MIN_RATE)       # never slower than MIN_RATE
    assert frame_period(10.0, 1.0) == pytest.approx(1.0)                   # nor faster than asked
    assert 0.0 < CPU_BUDGET < 1.0


def test_a_joint_is_sent_beyond_the_display_tolerance_or_at_rest_and_then_exactly():
    rts = rtsceres.VirtualRTS.preset("plt300")
    origins = joint_origins(rts.truth)
    with LiveView(rts, port=0, rate=MANUAL) as view:
        phi0, theta = 0.3, 1.4
        view.show(phi0, theta)
        view.update()
        view.update()
        np.testing.assert_allclose(view.body.shown_pose("telescope"), link_poses(origins, phi0, theta)["telescope"],
                                   atol=ROUND_OFF)
        alidade = np.array(view.body.links["alidade"].wxyz)
        telescope = np.array(view.body.links["telescope"].wxyz)
        # Turning slowly: within the tolerance of what is shown, nothing of the joint is sent ...
        for step in (0.4, 0.8):
            view.show(phi0 + step * DISPLAY_TOLERANCE, theta)
            view.update()
            np.testing.assert_array_equal(view.body.links["alidade"].wxyz, alidade)
        # ... until it stops: then the exact pose.
        view.update()
        phi1 = phi0 + 0.8 * DISPLAY_TOLERANCE
        assert shown_angle(view, "alidade", origins["phi"]) == pytest.approx(phi1, abs=ROUND_OFF)
        # Beyond the tolerance: sent in the same frame, and only the joint that moved.
        phi2 = phi1 + 5 * DISPLAY_TOLERANCE
        view.show(phi2, theta)
        view.update()
        assert shown_angle(view, "alidade", origins["phi"]) == pytest.approx(phi2, abs=ROUND_OFF)
        np.testing.assert_array_equal(view.body.links["telescope"].wxyz, telescope)
        np.testing.assert_allclose(view.body.shown_pose("edm"), np.asarray(rts.truth.tool_pose("edm", phi2, theta)),
                                   atol=ROUND_OFF)


def test_a_frame_with_nothing_new_sends_no_message():
    rts = rtsceres.VirtualRTS.preset("plt300")
    with LiveView(rts, port=0, rate=MANUAL) as view:
        view.show(0.5, 1.2, distance=3.0)
        view.update()
        view.update()
        view._panel_due = 0.0   # the panel's own rate limit is not what is tested here
        view.update()
        before, sent = messages(view), view.sent
        for _ in range(3 * 5):   # three looks at the image store too
            view.update()
        assert messages(view) == before and view.sent == sent
        view.show(0.5, 1.2, distance=3.5)   # one change: messages again
        view.update()
        assert messages(view) > before and view.sent == sent + 1


def test_a_view_of_an_idle_server_sends_nothing_frame_after_frame():
    with GeoComServer(rtsceres.VirtualRTS.preset("plt300"), port=0) as server, \
            LiveView.for_server(server, port=0, rate=50.0) as view:
        request(server.port, "%R1Q,9027:0.7,1.2,0,0,0", "%R1Q,2107:1")
        wait_for(lambda: "%R1Q,2107:1" in (view.panel.requests.content or ""), "the requests in the panel")
        wait_for(lambda: "**requests** 2" in view.panel.status.content, "the request count in the panel")
        frames, before, sent = view.frames, messages(view), view.sent
        wait_for(lambda: view.frames >= frames + 20, "twenty more frames")
        assert messages(view) == before and view.sent == sent
        request(server.port, "%R1Q,9027:0.9,1.2,0,0,0")
        wait_for(lambda: messages(view) > before, "the new pointing sent")


def test_a_turning_served_instrument_moves_the_telescope_in_the_next_frames():
    scene = rtsceres.Scene()
    scene.add("P1", (0.0, 40.0, 0.0))
    rts = rtsceres.VirtualRTS.preset("plt300", scene=scene).with_time(
        dynamics=rtsceres.AxisDynamics.typical(), clock="real-time")
    origins = joint_origins(rts.truth)
    with GeoComServer(rts, port=0) as server, LiveView.for_server(server, port=0, rate=50.0) as view:
        request(server.port, "%R1Q,6001:1", "%R1Q,6004:0.2,0.0")   # velocity control, 0.2 rad/s in Hz
        seen = []
        for _ in range(4):
            request(server.port, "%R1Q,2107:1")   # the served pointing moves with each request
            phi = server.instrument.phi
            frames = view.frames
            wait_for(lambda: view.frames >= frames + 3, "three more frames")
            # The served pointing has stood still for two frames: the page shows it exactly.
            assert shown_angle(view, "alidade", origins["phi"]) == pytest.approx(
                math.remainder(phi, 2 * math.pi), abs=1e-9)
            seen.append(phi)
        turned = np.diff(np.unwrap(seen))
        assert np.all(turned > DISPLAY_TOLERANCE), seen   # it did turn, frame after frame


def test_while_requests_stream_in_the_view_slows_to_the_streaming_rates_and_back_at_rest():
    from rtsceres.viewer.live_view import PANEL_RATE, STREAMING_PANEL_RATE, STREAMING_RATE

    assert STREAMING_RATE < 30.0 and STREAMING_PANEL_RATE < PANEL_RATE   # what the constants are for
    with GeoComServer(rtsceres.VirtualRTS.preset("plt300"), port=0) as server, \
            LiveView.for_server(server, port=0, rate=30.0) as view:
        view._stop.set()   # no frames of the thread's own: this test's update() calls are the frames
        view._thread.join(5.0)
        view.update()
        assert not view.streaming and view.frame_rate() == 30.0 and view.panel_rate() == PANEL_RATE
        request(server.port, "%R1Q,2107:1")
        t = time.monotonic()
        view._panel_due = 0.0
        view.update()   # a request came in since the last frame: streaming
        assert view.streaming
        assert view.frame_rate() == STREAMING_RATE and view.panel_rate() == STREAMING_PANEL_RATE
        # a stream's first panel update waits 1 / STREAMING_PANEL_RATE s (a shorter burst is shown
        # once it ends)
        assert "**requests** 1" not in view.panel.status.content
        assert view._panel_due >= t + 1.0 / STREAMING_PANEL_RATE
        request(server.port, "%R1Q,2107:1")
        t = time.monotonic()
        view._panel_due = 0.0
        view.update()   # still streaming, the panel due: sent
        assert view.streaming and "**requests** 2" in view.panel.status.content
        # the next panel update is due 1 / STREAMING_PANEL_RATE s later, not 1 / PANEL_RATE
        assert view._panel_due >= t + 1.0 / STREAMING_PANEL_RATE
        view.update()   # no request since: at rest, the full rates again
        assert not view.streaming and view.frame_rate() == 30.0 and view.panel_rate() == PANEL_RATE
    with GeoComServer(rtsceres.VirtualRTS.preset("plt300"), port=0) as server, \
            LiveView.for_server(server, port=0, rate=5.0) as view:
        view._stop.set()
        view._thread.join(5.0)
        request(server.port, "%R1Q,2107:1")
        view.update()
        assert view.streaming and view.frame_rate() == 5.0   # never faster than asked
    with pytest.raises(ValueError, match="streaming_rate"):
        LiveView(rtsceres.VirtualRTS.preset("plt300"), port=0, streaming_rate=0.0)
    with pytest.raises(ValueError, match="streaming_panel_rate"):
        LiveView(rtsceres.VirtualRTS.preset("plt300"), port=0, streaming_panel_rate=True)


class _Outgoing:
    """The messages a view queues for its page, by frame: wraps viser's queue_message (the one
    way out for the scene's and the GUI's messages)."""

    def __init__(self, view):
        self.frames, self._current = [], None
        server = view.server._websock_server
        queue = server.queue_message

        def record(message):
            if self._current is not None:
                self._current.append(type(message).__name__)
            queue(message)
        server.queue_message = record

    def frame(self, view):
        self._current = []
        view.update()
        self.frames.append(self._current)
        self._current = None


def _is_gui(name: str) -> bool:
    return name.startswith("Gui")


def _stream_frames(view, out, seconds, step=0.05):
    """Frames of a turning instrument while requests stream in (one logged before each frame),
    `step` s apart for `seconds`: the wall time they took."""
    t0, k = time.monotonic(), 0
    while time.monotonic() - t0 < seconds:
        k += 1
        view.show(0.3 + 0.01 * k, 1.4, distance=5.0 + 0.01 * k)
        view.requests(b"%R1Q,2108:0,1", b"%R1P,0,0:0,0.0,1.5707963,0.0")
        out.frame(view)
        time.sleep(step)
    return time.monotonic() - t0


def test_while_requests_stream_in_the_scene_is_sent_at_its_own_rate_and_the_panel_in_batches_of_its_own():
    from rtsceres.viewer.live_view import STREAMING_SCENE_RATE

    assert STREAMING_SCENE_RATE < 10.0   # what the constant is for: fewer batches that make the page draw
    rts = rtsceres.VirtualRTS.preset("plt300")
    with LiveView(rts, port=0, rate=20.0, streaming_rate=20.0, streaming_panel_rate=4.0,
                  streaming_scene_rate=1.0) as view:
        view._stop.set()   # this test's frames only
        view._thread.join(5.0)
        out = _Outgoing(view)
        view.show(0.3, 1.4, distance=5.0)
        out.frame(view)   # at rest: the pose and the panel go at once
        assert any(not _is_gui(m) for m in out.frames[-1]) and any(_is_gui(m) for m in out.frames[-1])
        sent = view.sent
        wall = _stream_frames(view, out, 2.6)
        assert view.streaming
        frames = out.frames[1:]
        scene = [f for f in frames if any(not _is_gui(m) for m in f)]
        panel_only = [f for f in frames if f and all(_is_gui(m) for m in f)]
        # The scene every 1 / 1.0 s less half a frame (20 a second) at most, the first one a
        # period after the stream began, and it is sent then.
        assert 2 <= len(scene) <= math.floor(wall / (1.0 - 0.5 / 20.0))
        assert "SetOrientationMessage" in scene[-1]
        # The panel keeps its own rate (4 a second) in frames that send nothing of the scene.
        assert len(panel_only) >= 4
        assert view.sent - sent == len(scene) + len(panel_only)
        # At rest (no request since the frame before) the pose is sent at once, exactly.
        origins = joint_origins(rts.truth)
        view.show(0.9, 1.4, distance=5.0)
        out.frame(view)
        assert "SetOrientationMessage" in out.frames[-1]
        assert shown_angle(view, "alidade", origins["phi"]) == pytest.approx(0.9, abs=ROUND_OFF)


def test_with_the_scene_at_the_frame_rate_every_streaming_frame_of_a_turn_sends_it():
    """The A of the comparison: streaming_scene_rate at the frame rate sends the scene in every
    frame of a turn (what the view did before the scene had a rate of its own)."""
    with LiveView(rtsceres.VirtualRTS.preset("plt300"), port=0, rate=20.0, streaming_rate=20.0,
                  streaming_scene_rate=20.0) as view:
        view._stop.set()
        view._thread.join(5.0)
        out = _Outgoing(view)
        _stream_frames(view, out, 1.0)
        scene = [f for f in out.frames if any(not _is_gui(m) for m in f)]
        assert len(scene) == len(out.frames) - 1 >= 10   # all but the stream's first frame
        view._defer_streams = False   # the A of bench_geocom --viewer: the stream's first frame too
        view.streaming = False
        time.sleep(0.1)
        out.frames.clear()
        _stream_frames(view, out, 0.5)
        assert all(any(not _is_gui(m) for m in f) for f in out.frames) and len(out.frames) >= 5
    with pytest.raises(ValueError, match="streaming_scene_rate"):
        LiveView(rtsceres.VirtualRTS.preset("plt300"), port=0, streaming_scene_rate=-1.0)


def test_a_burst_of_requests_shorter_than_a_period_sends_nothing_until_it_ends_then_all_at_once():
    rts = rtsceres.VirtualRTS.preset("plt300")
    origins = joint_origins(rts.truth)
    with LiveView(rts, port=0, rate=20.0, streaming_rate=20.0, streaming_panel_rate=2.0,
                  streaming_scene_rate=1.0) as view:
        view._stop.set()
        view._thread.join(5.0)
        out = _Outgoing(view)
        view.show(0.3, 1.4)
        out.frame(view)
        out.frame(view)
        status = view.panel.status.content
        _stream_frames(view, out, 0.3)   # under both periods (0.5 s and 1 s)
        assert all(f == [] for f in out.frames[2:]), out.frames[2:]
        last = view._last.phi
        out.frame(view)   # the first frame without a new request: at rest, everything at once
        assert not view.streaming
        assert "SetOrientationMessage" in out.frames[-1] and any(_is_gui(m) for m in out.frames[-1])
        assert view.panel.status.content != status
        assert shown_angle(view, "alidade", origins["phi"]) == pytest.approx(last, abs=ROUND_OFF)
