"""The GeoCOM server with time: velocity control, ATR lock on a moving prism, positioning and
tracking replies paced by the wall clock; geocompy as the client. References: the closed-form
ramps of the axes and the prism's own trajectory."""

import math
import socket
import time

import numpy as np
import pytest

import rtsceres
from rtsceres import AxisDynamics, MeasurementTiming, VirtualRTS
from rtsceres.geocom import GeoComServer

geocompy = pytest.importorskip("geocompy")
from geocompy.communication import open_socket  # noqa: E402
from geocompy.geo import GeoCom  # noqa: E402
from geocompy.geo.gcdata import ATRLock, Controller, EDMModeV2, Measurement  # noqa: E402
from geocompy.geo.gctypes import GeoComCode  # noqa: E402

V, A = 2.0, 3.0  # rad/s, rad/s^2
STANDARD = rtsceres.EDM_MODES["standard"].duration
TRACKING = rtsceres.EDM_MODES["tracking"].duration
# 15 decimals on the wire and a few operations on angles of a few radians.
EXACT = 1e-12
# Through the model's aiming (Newton to 1e-12 rad) inside the lock-on loop.
AIMED = 1e-9
# Times in floating point may round to just below a whole number of ticks.
TIME_EPS = 1e-9


def serve(sim):
    server = GeoComServer(sim, port=0)
    conn = open_socket("127.0.0.1", server.port, "tcp", timeout=10)
    return server, conn, GeoCom(conn)


def angles(tps):
    r = tps.tmc.get_angle()
    assert r.error == GeoComCode.OK
    return tuple(float(a) for a in r.params)


def test_velocity_control_moves_the_axes_as_time_passes():
    scene = rtsceres.Scene([("P", (0.0, 30.0, 0.0))])
    sim = VirtualRTS.preset("ideal", scene=scene, dynamics=AxisDynamics(V, A), timing=MeasurementTiming("standard"))
    server, conn, tps = serve(sim)
    with server, conn:
        assert tps.mot.set_velocity(0.1, 0.0).error == GeoComCode.MOT_NOT_CONFIG
        assert tps.mot.start_controller(Controller.POSITIONING).error == GeoComCode.OK
        assert tps.mot.set_velocity(0.1, 0.0).error == GeoComCode.MOT_NOT_OCONST
        assert tps.mot.stop_controller().error == GeoComCode.OK
        assert tps.mot.stop_controller().error == GeoComCode.MOT_NOT_BUSY
        assert tps.mot.start_controller(Controller.MOVE).error == GeoComCode.OK
        assert tps.mot.start_controller(Controller.MOVE).error == GeoComCode.MOT_BUSY
        assert tps.mot.set_velocity(0.1, -0.05).error == GeoComCode.OK
        tps.tmc.do_measurement()  # a standard distance measurement: 2.4 s pass
        hz, v = angles(tps)
        # ramps at A to the speeds, then constant: x = w t - w^2 / 2A
        assert hz == pytest.approx(0.1 * STANDARD - 0.1 ** 2 / (2 * A), abs=EXACT)
        assert v == pytest.approx(math.pi / 2 - (0.05 * STANDARD - 0.05 ** 2 / (2 * A)), abs=EXACT)
        assert tps.mot.stop_controller().error == GeoComCode.OK  # brakes: w^2 / 2A further
        hz_rest, _ = angles(tps)
        assert hz_rest == pytest.approx(hz + 0.1 ** 2 / (2 * A), abs=EXACT)
        tps.tmc.do_measurement()
        assert angles(tps)[0] == hz_rest  # at rest
        # tracking reads take the tracking mode's time: 0.15 s of motion between two reads
        tps.mot.start_controller(Controller.MOVE)
        tps.mot.set_velocity(0.1, 0.0)
        tps.tmc.do_measurement()  # past the ramp
        tps.tmc.do_measurement(Measurement.TRACK)
        first = float(tps.tmc.get_simple_measurement().params[0])
        second = float(tps.tmc.get_simple_measurement().params[0])
        assert second - first == pytest.approx(0.1 * TRACKING, abs=EXACT)
        # the EDM mode sets a single measurement's time: fast 0.8 s
        tps.tmc.do_measurement(Measurement.STOP)
        assert tps.tmc.set_edm_mode_v2(EDMModeV2.SINGLE_FAST).error == GeoComCode.OK
        before = angles(tps)[0]
        tps.tmc.do_measurement()
        assert angles(tps)[0] - before == pytest.approx(0.1 * rtsceres.EDM_MODES["fast"].duration, abs=EXACT)
        # outside -pi .. pi rad/s (geocompy clamps, so ask on a raw socket)
        with socket.create_connection(("127.0.0.1", server.port), timeout=5) as raw:
            raw.sendall(b"%R1Q,6004:4.0,0.0\r\n")
            assert raw.recv(100).startswith(b"%R1P,0,0:2")  # IVPARAM


def test_without_dynamics_velocity_control_starts_and_moves_with_the_clock():
    """A motorised instrument without a dynamics model starts the constant-speed controller; its
    axes run at the commanded speeds at once, as far as the clock runs: not at all in virtual time
    without timing, w * t over a measurement's time with timing (closed form, no ramp)."""
    server, conn, tps = serve(VirtualRTS.preset("ideal"))
    with server, conn:
        assert tps.mot.start_controller(Controller.MOVE).error == GeoComCode.OK
        assert tps.mot.set_velocity(0.1, -0.05).error == GeoComCode.OK
        assert angles(tps) == pytest.approx((0.0, math.pi / 2), abs=EXACT)  # no time passes
        assert tps.mot.stop_controller().error == GeoComCode.OK
        assert tps.mot.set_velocity(0.1, 0.0).error == GeoComCode.MOT_NOT_CONFIG
        assert tps.mot.get_lockon_status().params == ATRLock.NONE
    sim = VirtualRTS.preset("ideal", scene=rtsceres.Scene([("P", (0.0, 30.0, 0.0))]),
                            timing=MeasurementTiming("standard"))
    server, conn, tps = serve(sim)
    with server, conn:
        assert tps.mot.start_controller(Controller.MOVE).error == GeoComCode.OK
        assert tps.mot.set_velocity(0.1, -0.05).error == GeoComCode.OK
        tps.tmc.do_measurement()  # STANDARD seconds pass
        hz, v = angles(tps)
        assert hz == pytest.approx(0.1 * STANDARD, abs=EXACT)
        assert v == pytest.approx(math.pi / 2 - 0.05 * STANDARD, abs=EXACT)
        assert tps.mot.stop_controller().error == GeoComCode.OK  # stops at once, where it is
        tps.tmc.do_measurement()
        assert angles(tps) == pytest.approx((hz, v), abs=EXACT)
        assert tps.mot.start_controller(Controller.MOVE).error == GeoComCode.OK  # no speed left over
        tps.tmc.do_measurement()
        assert angles(tps) == pytest.approx((hz, v), abs=EXACT)


def test_without_dynamics_velocity_control_in_real_time_moves_by_the_wall_clock():
    """Real-time clock, no dynamics: the axes run at the commanded speed at once, so a reading
    lies between w times the shortest and the longest time that can have passed since the speed
    was set (bracketed by the client's own clock around the requests: no threshold)."""
    w = 0.05
    server, conn, tps = serve(VirtualRTS.preset("ideal", clock="real-time"))
    with server, conn:
        assert tps.mot.start_controller(Controller.MOVE).error == GeoComCode.OK
        before_set = time.monotonic()
        assert tps.mot.set_velocity(w, 0.0).error == GeoComCode.OK
        after_set = time.monotonic()
        time.sleep(0.05)
        before_read = time.monotonic()
        hz, v = angles(tps)
        after_read = time.monotonic()
        assert w * (before_read - after_set) - EXACT <= hz <= w * (after_read - before_set) + EXACT
        assert v == pytest.approx(math.pi / 2, abs=EXACT)
        assert tps.mot.stop_controller().error == GeoComCode.OK
        stopped = angles(tps)
        time.sleep(0.02)
        assert angles(tps) == pytest.approx(stopped, abs=EXACT)   # at rest after the stop


def circling(rate, start_fast_at=None):
    """A prism circling at 40 m on the horizon from Hz = 0, at `rate` rad/s (10 rad/s from
    `start_fast_at` on: far beyond the lock mode's speed)."""
    def xyz(t):
        a = rate * t if start_fast_at is None or t < start_fast_at else rate * start_fast_at + 10.0 * (t - start_fast_at)
        return np.array([40.0 * math.sin(a), 40.0 * math.cos(a), 0.0])
    return xyz


def test_lock_follows_a_moving_prism_until_it_outruns_the_axes():
    scene = rtsceres.Scene([("rover", circling(0.05, start_fast_at=6.0))])
    sim = VirtualRTS.preset("ideal", scene=scene, dynamics=AxisDynamics.typical(), timing=MeasurementTiming("standard"))
    server, conn, tps = serve(sim)
    with server, conn:
        assert tps.aus.switch_user_lock(True).error == GeoComCode.OK
        assert tps.aut.lock_in().error == GeoComCode.OK
        assert tps.mot.get_lockon_status().params == ATRLock.LOCK
        served = server.instrument
        t_lock = served._motion.time.now
        tps.tmc.do_measurement()  # 2.4 s pass; the axes follow the prism
        hz, v = angles(tps)
        # the loop reports the axes at its last tick, k / 20 s after the lock-in
        ticks = math.floor((served._motion.time.now - t_lock) * 20 + TIME_EPS)
        assert hz == pytest.approx(0.05 * (t_lock + ticks / 20), abs=AIMED)
        assert v == pytest.approx(math.pi / 2, abs=AIMED)
        assert tps.mot.get_lockon_status().params == ATRLock.LOCK
        tps.tmc.do_measurement()
        tps.tmc.do_measurement()  # at 6 s the prism speeds up to 10 rad/s: out of view, predicted, lost
        assert tps.mot.get_lockon_status().params == ATRLock.NONE


def test_replies_wait_for_the_motors_in_real_time():
    scene = rtsceres.Scene([("P", (0.0, 30.0, 0.0))])
    sim = VirtualRTS.preset("ideal", scene=scene, dynamics=AxisDynamics(V, A), clock="real-time",
                            timing=MeasurementTiming("tracking"))
    server, conn, tps = serve(sim)
    with server, conn:
        start = time.monotonic()
        assert tps.aut.turn_to(0.3, math.pi / 2).error == GeoComCode.OK
        assert time.monotonic() - start >= 2 * math.sqrt(0.3 / A)  # the triangular profile's time
        assert angles(tps)[0] == pytest.approx(0.3, abs=EXACT)
        tps.aut.turn_to(0.0, math.pi / 2)
        start = time.monotonic()
        tps.tmc.do_measurement()
        tps.tmc.do_measurement()
        assert time.monotonic() - start >= 2 * TRACKING
