"""The search programs and positioning modes over TCP, geocompy as the client: PowerSearch (next
prism in a direction, in a window, within the range limits), the user spiral, the fine-adjust
search range and mode, position mode 2 (AUT_FAST). Reference: the prisms' directions in closed
form on the ideal instrument (Hz = atan2(E, N), V = acos(H / r)), and the requests and reply
codes as geocompy's own client code sends and reads them."""

import math
import socket

import pytest

import rtsceres
from rtsceres.geocom import GeoComServer

pytest.importorskip("geocompy")
from geocompy.communication import open_socket  # noqa: E402
from geocompy.geo import GeoCom  # noqa: E402
from geocompy.geo.gctypes import GeoComCode  # noqa: E402

# 15 decimals on the wire and the ideal model's aiming (Newton to 1e-12 rad); geocompy itself
# sends angles with 6 decimals, so what it set is compared with its rounded value.
EXACT = 1e-9
R = 40.0


def _at(hz_deg: float, distance: float = R, elevation_deg: float = 0.0):
    hz, e = math.radians(hz_deg), math.radians(elevation_deg)
    return (distance * math.cos(e) * math.sin(hz), distance * math.cos(e) * math.cos(hz), distance * math.sin(e))


# A 30 deg / 40 m, B 45 deg / 200 m, C 100 deg, D 250 deg; E at 60 deg is beyond PowerSearch's
# 400 m, F at 70 deg 45 deg above the horizon (outside the fan), G at 80 deg behind a wall.
PRISMS = {"A": _at(30.0), "B": _at(45.0, 200.0), "C": _at(100.0), "D": _at(250.0), "E": _at(60.0, 500.0),
          "F": _at(70.0, R, 45.0), "G": _at(80.0)}


def _scene():
    scene = rtsceres.Scene()
    for name, xyz in PRISMS.items():
        scene.add(name, xyz)
    c, u = _at(80.0, 20.0), (math.cos(math.radians(80.0)), -math.sin(math.radians(80.0)), 0.0)  # across the ray
    scene.add_quad("wall", (c[0] - 2 * u[0], c[1] - 2 * u[1], 2.0), (4 * u[0], 4 * u[1], 0.0), (0.0, 0.0, -4.0))
    return scene


def _hz(name):
    x, y, _ = PRISMS[name]
    return math.atan2(x, y) % (2 * math.pi)


def _v(name):
    x, y, z = PRISMS[name]
    return math.acos(z / math.hypot(x, y, z))


@pytest.fixture()
def tps():
    sim = rtsceres.VirtualRTS.preset("ideal", scene=_scene())
    with GeoComServer(sim, port=0) as server:
        with open_socket("127.0.0.1", server.port, "tcp", timeout=10) as conn:
            yield GeoCom(conn)


def _on(tps, name):
    hz, v = (float(a) for a in tps.tmc.get_angle().params)
    assert abs(math.remainder(hz - _hz(name), 2 * math.pi)) < EXACT and abs(v - _v(name)) < EXACT, (name, hz, v)


def _turn(tps, hz_deg):
    assert tps.aut.turn_to(math.radians(hz_deg), math.pi / 2).error == GeoComCode.OK


def test_powersearch_finds_the_next_prism_in_the_direction_asked(tps):
    _turn(tps, 0.0)
    for name in ("A", "B", "C", "D", "A"):   # E too far, F outside the fan, G behind the wall
        assert tps.aut.powersearch_next("CLOCKWISE", False).error == GeoComCode.OK
        _on(tps, name)
    assert tps.aut.powersearch_next("COUNTERCLOCKWISE", False).error == GeoComCode.OK
    _on(tps, "D")
    _turn(tps, 35.0)   # 5 deg past A: a swing starts 10 gon back and finds it first
    assert tps.aut.powersearch_next("CLOCKWISE", True).error == GeoComCode.OK
    _on(tps, "A")
    _turn(tps, 35.0)
    assert tps.aut.powersearch_next("CLOCKWISE", False).error == GeoComCode.OK
    _on(tps, "B")


def test_powersearch_honours_the_range_limits_once_enabled(tps):
    assert tps.aut.set_powersearch_range(50, 400).error == GeoComCode.OK
    _turn(tps, 0.0)
    assert tps.aut.powersearch_next("CLOCKWISE", False).error == GeoComCode.OK
    _on(tps, "A")   # limits set but not enabled: 0 .. 400 m
    assert tps.aut.switch_powersearch_range(True).error == GeoComCode.OK
    _turn(tps, 0.0)
    for _ in range(3):   # only B is within 50 .. 400 m: found from anywhere
        assert tps.aut.powersearch_next("CLOCKWISE", False).error == GeoComCode.OK
        _on(tps, "B")
    assert tps.aut.set_powersearch_range(0, 30).error == GeoComCode.OK   # nothing within 30 m
    _turn(tps, 10.0)
    assert tps.aut.powersearch_next("CLOCKWISE", False).error == GeoComCode.AUT_NO_TARGET
    hz, _ = (float(a) for a in tps.tmc.get_angle().params)
    assert hz == pytest.approx(round(math.radians(10.0), 6), abs=EXACT)   # the motors stay (geocompy: 6 decimals)
    for closest, farthest in ((50, 55), (-1, 100), (0, 401)):
        assert tps.aut.set_powersearch_range(closest, farthest).error == GeoComCode.IVPARAM


def test_powersearch_in_the_search_window(tps):
    _turn(tps, 0.0)
    assert tps.aut.powersearch_window().error == GeoComCode.AUT_NO_WORKING_AREA   # no window yet
    w = math.radians(20.0)
    assert tps.aut.set_search_area(math.radians(100.0), math.pi / 2, w, w, False).error == GeoComCode.OK
    assert tps.aut.powersearch_window().error == GeoComCode.AUT_NO_WORKING_AREA   # not enabled
    assert tps.aut.set_search_area(math.radians(100.0), math.pi / 2, w, w, True).error == GeoComCode.OK
    area = tps.aut.get_search_area()
    assert area.error == GeoComCode.OK
    sent = [round(x, 6) for x in (math.radians(100.0), math.pi / 2, w, w)]   # geocompy sends 6 decimals
    assert [float(a) for a in area.params[:4]] == pytest.approx(sent, abs=EXACT)
    assert area.params[4] is True
    assert tps.aut.powersearch_window().error == GeoComCode.OK
    _on(tps, "C")
    # the window is in circle readings: after an orientation of +90 deg, C reads 190 deg
    assert tps.tmc.set_azimuth(_hz("C") + math.pi / 2).error == GeoComCode.OK
    _turn(tps, 0.0)
    assert tps.aut.powersearch_window().error == GeoComCode.AUT_NO_TARGET
    assert tps.aut.set_search_area(math.radians(190.0), math.pi / 2, w, w, True).error == GeoComCode.OK
    assert tps.aut.powersearch_window().error == GeoComCode.OK
    hz, v = (float(a) for a in tps.tmc.get_angle().params)
    assert hz == pytest.approx(round(_hz("C") + math.pi / 2, 6), abs=EXACT) and v == pytest.approx(_v("C"), abs=EXACT)
    assert tps.aut.set_search_area(0.0, math.pi / 2, 7.0, w, True).error == GeoComCode.IVPARAM


def test_fine_adjust_searches_its_range_and_no_further(tps):
    _turn(tps, 30.0 + 1.15)   # 1.15 deg off A: outside the ATR's field
    assert tps.aut.fine_adjust(math.radians(2.0), math.radians(2.0)).error == GeoComCode.AUT_NO_TARGET
    hz, _ = (float(a) for a in tps.tmc.get_angle().params)
    assert hz == pytest.approx(round(math.radians(31.15), 6), abs=EXACT)   # stayed (geocompy sends 6 decimals)
    assert tps.aut.fine_adjust(math.radians(20.0), math.radians(20.0)).error == GeoComCode.OK
    _on(tps, "A")
    assert tps.aut.set_fine_adjust_mode("POINT").error == GeoComCode.OK
    assert tps.aut.get_fine_adjust_mode().params.value == 1
    assert tps.aut.fine_adjust(0.0, 0.0).error == GeoComCode.OK   # in the ATR's field already
    _on(tps, "A")


def test_the_user_spiral_is_bap_search_targets_window(tps):
    assert [float(a) for a in tps.aut.get_spiral().params] == pytest.approx([0.2, 0.2], abs=EXACT)
    assert tps.aut.set_spiral(0.1, 0.1).error == GeoComCode.OK
    assert [float(a) for a in tps.aut.get_spiral().params] == pytest.approx([0.1, 0.1], abs=EXACT)
    _turn(tps, 25.0)   # A 5 deg (0.087 rad) away: outside +-0.05 rad
    assert tps.bap.search_target().error == GeoComCode.AUT_NO_TARGET
    assert tps.aut.set_spiral(0.3, 0.3).error == GeoComCode.OK
    assert tps.bap.search_target().error == GeoComCode.OK
    _on(tps, "A")


def test_position_mode_2_fast_positions_and_changes_face(tps):
    hz = math.radians(100.0)
    assert tps.request(9027, [hz, math.pi / 2, 2, 1, 0]).error == GeoComCode.OK   # AUT_FAST with ATR
    _on(tps, "C")
    assert tps.request(9028, [2, 0, 0]).error == GeoComCode.OK
    h2, v2 = (float(a) for a in tps.tmc.get_angle().params)
    assert h2 == pytest.approx(_hz("C") + math.pi, abs=EXACT) and v2 == pytest.approx(2 * math.pi - _v("C"), abs=EXACT)
    assert tps.request(9027, [hz, math.pi / 2, 3, 0, 0]).error == GeoComCode.IVPARAM
    assert tps.request(9028, [3, 0, 0]).error == GeoComCode.IVPARAM


def test_search_requests_with_bad_parameters_or_without_atr_answer_a_code():
    with GeoComServer(rtsceres.VirtualRTS.preset("ideal", scene=_scene()), port=0, atr=False) as server:
        with socket.create_connection(("127.0.0.1", server.port), timeout=5) as raw:
            for line in (b"%R1Q,9051:1,0", b"%R1Q,9052:", b"%R1Q,17020:", b"%R1Q,9040:"):
                raw.sendall(line + b"\r\n")
                assert raw.recv(100) == b"%R1P,0,0:27\r\n", line   # NA
    with GeoComServer(rtsceres.VirtualRTS.preset("ideal", scene=_scene()), port=0) as server:
        with socket.create_connection(("127.0.0.1", server.port), timeout=5) as raw:
            for line in (b"%R1Q,9051:0,0", b"%R1Q,9051:2,1", b"%R1Q,9031:3", b"%R1Q,9041:-0.1,0.1",
                         b"%R1Q,9043:1e300,0,0.1,0.1,1", b"%R1Q,9047:x,10"):
                raw.sendall(line + b"\r\n")
                assert raw.recv(100) == b"%R1P,0,0:2\r\n", line   # IVPARAM
            raw.sendall(b"%R1Q,9051:-1\r\n")   # swing defaults to 0
            assert raw.recv(100) == b"%R1P,0,0:0\r\n"
