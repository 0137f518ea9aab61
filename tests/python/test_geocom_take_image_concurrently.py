"""CAM_TakeImage renders off the request path: while one client's image renders, the other
clients' requests are answered, and that client gets its reply when the image is stored. Checked
by order, not by time: the rendering is held until the other client has had its replies."""

import socket
import threading

import pytest

import rtsceres
from rtsceres.geocom import GeoComServer
from rtsceres.scene import rendering

CAMERA = rtsceres.CameraIntrinsics(fu=600.0, fv=600.0, cu=319.5, cv=239.5, skew=0.0, width=640, height=480)
# Seconds a blocked step may wait before the test fails instead of hanging (never a threshold on
# how fast anything is: every wait below ends as soon as what it waits for happens).
HANG = 20.0


def _scene():
    scene = rtsceres.Scene()
    scene.add_quad("wall", (-3.0, 9.5, 3.0), (6.0, 0.0, 0.0), (0.0, 0.0, -6.0), texture=rtsceres.Checkerboard(8, 8))
    scene.add("P1", (0.0, 40.0, 0.0))
    return scene


def _read_line(sock) -> bytes:
    data = b""
    while not data.endswith(b"\r\n"):
        chunk = sock.recv(1)
        if not chunk:
            raise ConnectionError(f"closed after {data!r}")
        data += chunk
    return data


@pytest.fixture()
def held_render(monkeypatch):
    """rendering.render that signals when it starts and waits until released (bounded)."""
    started, release = threading.Event(), threading.Event()
    original = rendering.render

    def render(*args, **kwargs):
        started.set()
        release.wait(HANG)
        return original(*args, **kwargs)

    monkeypatch.setattr(rendering, "render", render)
    yield started, release
    release.set()


def test_other_clients_are_answered_while_an_image_renders(held_render):
    started, release = held_render
    sim = rtsceres.VirtualRTS(camera=CAMERA, scene=_scene())
    with GeoComServer(sim, port=0) as server:
        a = socket.create_connection(("127.0.0.1", server.port), timeout=HANG)
        b = socket.create_connection(("127.0.0.1", server.port), timeout=HANG)
        with a, b:
            a.sendall(b"%R1Q,23622:0,\"big\",0\r\n")
            assert _read_line(a) == b"%R1P,0,0:0\r\n"
            a.sendall(b"%R1Q,23623,7:0\r\n%R1Q,5003,8:\r\n")   # take the image, then one more request
            assert started.wait(HANG), "the rendering never started"
            for k in range(20):   # B: answered while A's image is held in its rendering
                b.sendall(f"%R1Q,2107,{k + 1}:0\r\n".encode())
                assert _read_line(b).startswith(f"%R1P,0,{k + 1}:0,".encode())
            b.sendall(b"%R1Q,23623,99:0\r\n")   # a second image while one renders: not ready
            assert _read_line(b) == b"%R1P,0,99:13824\r\n"
            a.setblocking(False)
            with pytest.raises(BlockingIOError):
                a.recv(1)   # A has no reply yet: its image is still rendering
            a.setblocking(True)
            a.settimeout(HANG)
            release.set()
            assert _read_line(a) == b"%R1P,0,7:0\r\n"   # the image's reply, then A's next, in order
            assert _read_line(a).startswith(b"%R1P,0,8:0,")
        data = server.instrument.images.read("big_0.png")
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and server.instrument.image_number == 1


def test_direct_handle_still_renders_in_the_callers_thread():
    served = GeoComServer(rtsceres.VirtualRTS(camera=CAMERA, scene=_scene()), port=0)
    with served as server:
        s = server.instrument
        assert s.handle(b"%R1Q,23623:0") == b"%R1P,0,0:0\r\n"
        assert s.handle(b"%R1Q,23623:0") == b"%R1P,0,0:0\r\n"   # the number moved on: image_1
        assert [f.name for f in s.images.files()] == ["image_0.png", "image_1.png"]
