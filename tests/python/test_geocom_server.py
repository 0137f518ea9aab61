"""The GeoCOM server against geocompy (the third-party client), raw sockets and a fuzz loop.

References are independent of the server's code: geocompy's own CRC and parsers, the closed-form
reduction formulas of the manual on the ideal instrument, and the VirtualRTS's physical kinematics
(``pose``, ``measure``, ``backproject``) where the server computes from the instrument's DH model.
"""

import math
import os
import random
import re
import socket
import time

import numpy as np
import pytest

import rtsceres
from conftest import geocom_ask, geocom_connect
from rtsceres.geocom import GeoComServer, ReturnCode, crc16_arc
from rtsceres.geocom.server import MAX_CLIENTS
from rtsceres.geocom.wire import MAX_LINE

geocompy = pytest.importorskip("geocompy")
from geocompy.communication import crc16_bytewise, open_serial, open_socket  # noqa: E402
from geocompy.geo import GeoCom  # noqa: E402
from geocompy.geo.gctypes import GeoComCode  # noqa: E402

# Round-off of 15 decimals on the wire (5e-16) times a few operations, and the DH model ``truth``
# the server computes with against the VirtualRTS's physical kinematics (both exact to ~1e-15 m).
EXACT = 1e-12
# geocompy sends angles with 6 decimals: a commanded angle lands within half a unit of the 6th.
ROUNDED = 0.5e-6 + 1e-15
REPLY = re.compile(rb"%R1P,\d+,\d+(,\d+)?:\d+(,[^\r\n]*)?\r\n")


def _scene():
    scene = rtsceres.Scene()
    scene.add("P1", (3.0, 40.0, 1.5))
    scene.add("wall", (-20.0, 5.0, 2.0), kind="reflectorless")
    return scene


@pytest.fixture(scope="module")
def survey():
    return rtsceres.VirtualRTS.preset("survey", scene=_scene())


@pytest.fixture(scope="module")
def session(survey, tmp_path_factory):
    out = tmp_path_factory.mktemp("images")
    with GeoComServer(survey, port=0, output_dir=out) as server:
        with open_socket("127.0.0.1", server.port, "tcp", timeout=5) as conn:
            yield GeoCom(conn), server, out




# --------------------------------------------------------------------------- wire format


def test_crc16_arc_check_value_and_geocompy():
    assert crc16_arc(b"123456789") == 0xBB3D  # the catalogued check value of CRC-16/ARC
    rng = random.Random(3)
    for _ in range(200):
        text = "".join(chr(rng.randrange(32, 127)) for _ in range(rng.randrange(0, 80)))
        assert crc16_arc(text.encode()) == crc16_bytewise(text)
    assert crc16_arc(b"%R1Q,0,10:") == 57596  # the example request of the reference


def test_geocompy_with_checksums(survey):
    with GeoComServer(survey, port=0) as server:
        with open_socket("127.0.0.1", server.port, "tcp", timeout=5) as conn:
            tps = GeoCom(conn, checksum=True)
            r = tps.tmc.get_angle()
            assert r.error == GeoComCode.OK, r
            assert re.fullmatch(r"%R1P,0,\d+,\d+:0,.*", r.response)  # answered with a CRC
        with geocom_connect(server.port) as s:
            assert geocom_ask(s, b"%R1Q,0,10,57596:\r\n") == b"%R1P,0,10," + str(crc16_arc(b"%R1P,0,10:0")).encode() + b":0\r\n"
            assert geocom_ask(s, b"%R1Q,0,10,57597:\r\n").startswith(b"%R1P,3101,10:")


# --------------------------------------------------------------------------- semantics via geocompy


def test_handshake_identity_and_unknown_rpc(session):
    tps, server, _ = session
    assert tps.precision == 15
    assert tps.csv.get_instrument_name().params == "rtsceres survey"
    config = tps.csv.get_instrument_configuration().params
    assert "MOTORIZED" in str(config[1]) and "ATR" in str(config[1])
    r = tps.request(9999)
    assert r.error == GeoComCode.COM_PROC_UNAVAIL and r.response.startswith("%R1P,3081,")


def test_readings_are_the_rounded_commanded_angles(session, survey):
    tps, server, _ = session
    hz, v = 1.2345678912345, 1.4567891234567
    assert tps.aut.turn_to(hz, v).error == GeoComCode.OK
    rhz, rv = (float(a) for a in tps.tmc.get_angle().params)
    assert abs(rhz - hz) <= ROUNDED and abs(rv - v) <= ROUNDED
    assert abs(rhz - round(hz, 6)) <= EXACT and abs(rv - round(v, 6)) <= EXACT
    assert tps.tmc.get_face().params.name == "F1"
    assert tps.aut.change_face().error == GeoComCode.OK
    chz, cv = (float(a) for a in tps.tmc.get_angle().params)
    assert abs(chz - (rhz + math.pi)) <= EXACT and abs(cv - (2 * math.pi - rv)) <= EXACT
    assert tps.tmc.get_face().params.name == "F2"


def test_distance_to_a_prism_in_the_beam_and_none_elsewhere(session, survey):
    tps, server, _ = session
    target = survey.scene["P1"].xyz
    m = survey.measure("P1")  # physical aim, face I
    assert tps.aut.turn_to(m.hz, m.v).error == GeoComCode.OK  # within 1e-6 rad: 40 um at 40 m, in the beam
    hz, v = (float(a) for a in tps.tmc.get_angle().params)
    assert tps.tmc.do_measurement().error == GeoComCode.OK
    r = tps.tmc.get_simple_measurement()
    assert r.error == GeoComCode.OK
    edm = survey.pose("edm", hz, v)
    assert abs(r.params[2] - np.linalg.norm(target - edm[:3, 3])) <= EXACT
    # any motion drops the distance; nothing in the beam: angles only / no distance
    tps.aut.turn_to(m.hz + 0.3, m.v)
    assert tps.tmc.get_simple_measurement().error == GeoComCode.TMC_ANGLE_OK
    tps.tmc.do_measurement()
    r = tps.tmc.get_simple_measurement()
    assert r.error == GeoComCode.TMC_ANGLE_OK and r.params[2] == 0.0
    assert tps.tmc.get_coordinate().error == GeoComCode.TMC_DIST_ERROR


def test_atr_aims_with_the_instrument_kinematics(session, survey):
    tps, server, _ = session
    m = survey.measure("P1")
    assert tps.aut.turn_to(m.hz + 0.005, m.v - 0.004, atrmode="TARGET").error == GeoComCode.OK
    hz, v = (float(a) for a in tps.tmc.get_angle().params)
    assert abs(hz - m.hz) <= 1e-9 and abs(v - m.v) <= 1e-9  # Newton aims of two implementations
    r = tps.aut.turn_to(m.hz + 0.2, m.v, atrmode="TARGET")  # 0.2 rad off: outside the ATR field
    assert r.error == GeoComCode.AUT_NO_TARGET
    assert tps.aut.search(0.5, 0.2).error == GeoComCode.OK  # a search window that holds it
    hz, v = (float(a) for a in tps.tmc.get_angle().params)
    assert abs(hz - m.hz) <= 1e-9 and abs(v - m.v) <= 1e-9


def test_reflectorless_target_type(session, survey):
    tps, server, _ = session
    m = survey.measure("wall")
    tps.aut.turn_to(m.hz, m.v)
    tps.tmc.do_measurement()
    assert tps.tmc.get_simple_measurement().error == GeoComCode.TMC_ANGLE_OK  # prism mode ignores the wall
    assert tps.bap.set_target_type("DIRECT").error == GeoComCode.OK
    r = tps.bap.measure_distance_angle()
    assert r.error == GeoComCode.OK
    assert abs(r.params[2] - m.slope_distance) <= 1e-6  # the wall is 1e-6 rad * 20 m off the rounded line
    tps.bap.set_target_type("REFLECTOR")


def test_station_orientation_heights_prism_and_ppm_by_the_manuals_formulas():
    # the ideal instrument: the EDM ray is the manual's sphere, so the closed form is the reference
    scene = rtsceres.Scene()
    scene.add("P", (12.0, 35.0, -2.0))
    ideal = rtsceres.VirtualRTS.preset("ideal", scene=scene)
    with GeoComServer(ideal, port=0) as server, open_socket("127.0.0.1", server.port, "tcp", timeout=5) as conn:
        tps = GeoCom(conn)
        e0, n0, h0, hi, ht, pc, ppm = 1000.0, 2000.0, 300.0, 1.55, 1.8, 0.0175, 12.5
        assert tps.tmc.set_station(geocompy.data.Coordinate(e0, n0, h0), hi).error == GeoComCode.OK
        assert tps.tmc.set_target_height(ht).error == GeoComCode.OK
        m = ideal.measure("P")
        tps.aut.turn_to(m.hz, m.v)
        hz_before = float(tps.tmc.get_angle().params[0])
        assert tps.tmc.set_azimuth(0.5).error == GeoComCode.OK  # this reading becomes 0.5 rad
        assert abs(float(tps.tmc.get_angle().params[0]) - 0.5) <= EXACT
        assert tps.tmc.set_prism_correction(pc).error == GeoComCode.OK
        assert tps.tmc.set_atmospheric_correction_ppm(ppm).error == GeoComCode.OK
        tps.tmc.do_measurement()
        hz, v, d = tps.tmc.get_simple_measurement().params
        hz, v = float(hz), float(v)
        assert abs(d - (np.linalg.norm(scene["P"].xyz) * (1 + ppm * 1e-6) + pc)) <= 1e-9
        e, n, h = tps.tmc.get_simple_coordinate().params
        assert abs(e - (e0 + d * math.sin(v) * math.sin(hz))) <= 1e-9
        assert abs(n - (n0 + d * math.sin(v) * math.cos(hz))) <= 1e-9
        assert abs(h - (h0 + hi + d * math.cos(v) - ht)) <= 1e-9
        assert abs(hz - 0.5) <= EXACT and hz_before != hz
        # turning to a reading applies the orientation: the motors go to reading - orientation
        tps.aut.turn_to(1.0, 1.2)
        assert abs(float(tps.tmc.get_angle().params[0]) - 1.0) <= EXACT
        station, height = tps.tmc.get_station().params
        assert (station.x, station.y, station.z, height) == (e0, n0, h0, hi)


def test_camera_orientation_reproduces_backprojection(session, survey):
    tps, server, _ = session
    tps.aut.turn_to(0.7, 1.3)
    hz, v = (float(a) for a in tps.tmc.get_angle().params)
    cu, cv, f, pixel = tps.cam.get_overview_interior_orientation().params
    c, yaw, pitch, roll = tps.cam.get_overview_exterior_orientation().params
    R = rtsceres.euler_zyx_to_rotation(float(roll), float(pitch), float(yaw))
    fu = f / pixel
    cam = survey.camera
    assert abs(cu - cam.cu) <= EXACT and abs(fu - cam.fu) <= 1e-9
    for u, w, d in ((cu, cv, 1.0), (100.0, 800.0, 5.0)):
        ray = np.array([(u - cu) / fu, (w - cv) / fu, 1.0])
        p = np.array([c.x, c.y, c.z]) + d * R @ (ray / np.linalg.norm(ray))
        assert np.max(np.abs(p - survey.backproject(hz, v, u, w, d))) <= EXACT
    w, h = tps.cam.get_sensor_size().params
    assert (w, h) == (cam.width, cam.height)
    hfov, vfov = (float(a) for a in tps.cam.get_camera_fov().params)
    assert abs(hfov - 2 * math.atan(cam.width / 2 / cam.fu)) <= EXACT
    x, y = tps.cam.get_overview_crosshair().params
    T = survey.pose("cam", hz, v)  # the physical camera pose and the pinhole of the intrinsics
    l = T[:3, :3].T @ (survey.measure_edm(hz, v, 10.0) - T[:3, 3])
    assert abs(x - (cam.fu * l[0] / l[2] + cam.skew * l[1] / l[2] + cam.cu)) <= 1e-6
    assert abs(y - (cam.fv * l[1] / l[2] + cam.cv)) <= 1e-6


def test_take_image_writes_only_file_names_into_the_output_directory(session):
    tps, server, out = session
    for bad in ("../escape", "/tmp/x", "a/b", ".hidden", "x" * 70):
        assert tps.cam.set_actual_image_name(bad, 0).error == GeoComCode.IVPARAM
    assert tps.cam.set_actual_image_name("shot", 7).error == GeoComCode.OK
    assert tps.cam.take_image().error == GeoComCode.OK
    assert os.listdir(out) == ["shot_7.png"]
    with open(out / "shot_7.png", "rb") as f:
        assert f.read(8) == b"\x89PNG\r\n\x1a\n"   # the PNG signature (ISO/IEC 15948)
    # an existing file is never replaced: the same name again answers NA and leaves it as it was
    before = (out / "shot_7.png").read_bytes()
    assert tps.cam.set_actual_image_name("shot", 7).error == GeoComCode.OK
    assert tps.cam.take_image().error == GeoComCode.NA
    assert (out / "shot_7.png").read_bytes() == before and os.listdir(out) == ["shot_7.png"]


def test_instrument_without_motors_or_camera():
    model = rtsceres.VirtualRTS.preset("ideal").truth
    bare = rtsceres.KinematicModel(base=model.base, joints=model.joints, tools={"edm": model.tools["edm"]})
    with GeoComServer(bare, port=0, motorized=False) as server, geocom_connect(server.port) as s:
        assert geocom_ask(s, b"%R1Q,9027,1:0.0,1.0,0,0,0\r\n") == b"%R1P,3081,1:0\r\n"  # no motors
        assert geocom_ask(s, b"%R1Q,23602,2:1\r\n") == b"%R1P,0,2:27\r\n"  # no camera: NA
        assert geocom_ask(s, b"%R1Q,5035,3:\r\n") == b"%R1P,0,3:0,600,1536\r\n"  # no MOTORIZED / ATR bits


# --------------------------------------------------------------------------- faults


def test_bad_requests_get_error_replies(survey):
    with GeoComServer(survey, port=0) as server, geocom_connect(server.port) as s:
        assert geocom_ask(s, b"hello\r\n") == b"%R1P,3080,0:0\r\n"
        assert geocom_ask(s, b"%R1Q,2108,5:1\r\n") == b"%R1P,0,5:2\r\n"  # one parameter short: IVPARAM
        assert geocom_ask(s, b"%R1Q,2108,6:x,1\r\n") == b"%R1P,0,6:2\r\n"  # not an integer
        assert geocom_ask(s, b"%R1Q,2019,7:nan,0,1\r\n") == b"%R1P,0,7:2\r\n"  # not finite
        assert geocom_ask(s, b"%R1Q,2019,8:1e-3,0,1\r\n") == b"%R1P,0,8:0\r\n"  # exponent notation is a number
        assert geocom_ask(s, b"%R1Q,107,9:0x0F\r\n") == b"%R1P,0,9:0\r\n"  # hex integers
        assert geocom_ask(s, b"%R1Q,70000,1:\r\n") == b"%R1P,3080,0:0\r\n"
        assert geocom_ask(s, b"\x00\xff\xfe garbage\r\n") == b"%R1P,3080,0:0\r\n"
        s.sendall(b"\r\n\n\r\n")  # blank lines: no reply
        s.sendall(b"half a line from a vanished client\n")  # a bare LF clears it, unanswered
        assert geocom_ask(s, b"%R1Q,0,11:\r\n") == b"%R1P,0,11:0\r\n"
        # an over-long line: one error reply, then the stream goes on
        s.sendall(b"%R1Q,0,1:" + b"1" * (3 * MAX_LINE))
        s.sendall(b"1" * MAX_LINE + b"\r\n%R1Q,0,12:\r\n")
        data = b""
        while data.count(b"\r\n") < 2:
            data += s.recv(4096)
        assert data == b"%R1P,3080,0:0\r\n%R1P,0,12:0\r\n"
        # a half line waits for its end
        s.sendall(b"%R1Q,0,")
        time.sleep(0.05)
        assert geocom_ask(s, b"13:\r\n") == b"%R1P,0,13:0\r\n"


def test_vanishing_and_many_clients_leave_the_server_serving(survey):
    with GeoComServer(survey, port=0) as server:
        for _ in range(5):  # clients that vanish mid-request
            s = geocom_connect(server.port)
            s.sendall(b"%R1Q,2108,1:0,")
            s.close()
        crowd = [geocom_connect(server.port) for _ in range(MAX_CLIENTS + 8)]
        served = 0
        for s in crowd:
            s.settimeout(0.2)
            try:
                served += geocom_ask(s, b"%R1Q,0,1:\r\n") == b"%R1P,0,1:0\r\n"
            except socket.timeout:
                pass
        assert served == MAX_CLIENTS  # the rest wait in the backlog, never cut off mid-request
        for s in crowd[:8]:
            s.close()
        for s in crowd[MAX_CLIENTS:]:  # served once slots free, their waiting requests answered
            s.settimeout(5)
            data = s.recv(100)
            assert data == b"%R1P,0,1:0\r\n"
        for s in crowd[8:]:
            s.close()


FUZZ_LINES = 3000  # bounded in count ...
FUZZ_SECONDS = 4.0  # ... and in time


def test_fuzz_never_crashes_or_hangs(survey):
    rng = random.Random(12)
    rpcs = [0, 107, 2003, 2008, 2019, 2082, 2108, 2113, 9027, 9028, 9029, 17017, 23603, 23608, 23622, 23623, 9081]
    pieces = ["0", "1", "-1", "1.5", "1e308", "-1e-308", '"x"', '"a,b"', "'0C'", "", "0x7fffffffffffffff", "nan",
              "inf", "99999999999999999999", '"\\"', "\x7f", ",,,"]
    with GeoComServer(survey, port=0) as server, geocom_connect(server.port) as s:
        start = time.monotonic()
        for k in range(FUZZ_LINES):
            if time.monotonic() - start > FUZZ_SECONDS:
                break
            choice = rng.random()
            if choice < 0.3:
                line = bytes(rng.randrange(256) for _ in range(rng.randrange(1, 60))).replace(b"\n", b"")
            else:
                params = ",".join(rng.choice(pieces) for _ in range(rng.randrange(0, 7)))
                line = f"%R1Q,{rng.choice(rpcs)},{k % 65536}:{params}".encode("latin-1")
            if not line.strip(b"\r\n"):
                continue
            reply = geocom_ask(s, line + b"\r\n")
            assert REPLY.fullmatch(reply), (line, reply)
        assert geocom_ask(s, b"%R1Q,0,1:\r\n") == b"%R1P,0,1:0\r\n"
        assert server._thread.is_alive()


# --------------------------------------------------------------------------- serial line


def test_serial_pseudo_terminal(survey, tmp_path):
    serial = pytest.importorskip("serial")
    path = str(tmp_path / "rts")
    with GeoComServer(survey, serial=path) as server:
        assert os.path.islink(path) and server.address == f"serial:{path}"
        with pytest.raises(FileExistsError):
            GeoComServer(survey, serial=path)
        with serial.Serial(path, 115200, timeout=2) as line:
            line.write(b"%R1Q,2108,1:0,")  # what a client left half-written before it vanished
            line.write(b"\n%R1Q,0,4:\r\n")  # geocompy's leading LF clears it
            assert line.readline() == b"%R1P,0,4:0\r\n"
            line.write(b"%R1Q,5004:\r\n")  # no TrId, as pygeocom sends
            assert line.readline() == b'%R1P,0,0:0,"rtsceres survey"\r\n'
    assert not os.path.lexists(path)
