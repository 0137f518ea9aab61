"""Time on the simulated instruments: positioning durations and positions in motion against the
closed-form profile, measurement timing, velocity control, real-time pacing, copies."""

import copy
import math
import time

import numpy as np
import pytest

import rtsceres
from rtsceres import AxisDynamics, MeasurementTiming, ModelRTS, VirtualRTS

V, A = 2.0, 3.0  # rad/s, rad/s^2: moves below v^2 / a = 4/3 rad are triangles
# Closed forms against profiles evaluated on angles of a few radians: a few thousand ulps at most.
ROUND_OFF = 1e-12
# Through the instrument's aiming (Newton to 1e-12 rad) and a tracking loop: 1e-9 rad.
AIMED = 1e-9
# Frame times k / rate computed in floating point: a frame "at" t may round to just below it.
FRAME_EPS = 1e-9


def trapezoid_time(distance):
    return distance / V + V / A if distance >= V * V / A else 2.0 * math.sqrt(distance / A)


def test_without_dynamics_nothing_takes_time():
    drv = VirtualRTS.preset("plt300", scene=rtsceres.Scene([("P", (3.0, 4.0, 1.0))]))
    assert drv.turn_to(1.0, 1.2) == 0.0 and drv.change_face() == 0.0
    m = drv.measure("P")
    assert drv.time == 0.0 and m.time == 0.0 and drv.image_points().time == 0.0
    assert drv.dynamics is None and drv.timing is None
    with pytest.raises(ValueError, match="needs axis dynamics"):
        drv.set_velocity(0.1, 0.0)


@pytest.mark.parametrize("kind", ["virtual", "model"])
def test_turn_to_takes_the_slower_axis_profile_the_short_way(kind):
    dyn = AxisDynamics(V, A)
    drv = VirtualRTS.preset("ideal", dynamics=dyn) if kind == "virtual" else ModelRTS(
        VirtualRTS.preset("ideal").truth, dynamics=(dyn, dyn.replace(max_speed=1.0)))
    drv.turn_to(0.1, 1.0)
    start = drv.time
    # Hz 0.1 -> 6.2 is 0.183 rad the short way (backwards); V 1.0 -> 2.5 is 1.5 rad
    seconds = drv.turn_to(6.2, 2.5)
    hz_time = trapezoid_time(2 * math.pi - 6.1)
    v_time = trapezoid_time(1.5) if kind == "virtual" else 1.5 / 1.0 + 1.0 / A  # V capped at 1 rad/s
    assert seconds == pytest.approx(max(hz_time, v_time), rel=ROUND_OFF)
    assert drv.time == pytest.approx(start + seconds, rel=ROUND_OFF)
    assert drv.pointing == pytest.approx((6.2, 2.5), abs=ROUND_OFF)


def test_pointing_while_moving_follows_the_profile():
    drv = VirtualRTS.preset("ideal", dynamics=AxisDynamics(V, A))
    drv.set_velocity(0.0, 0.0)  # at rest at the start pointing (0, pi/2)
    drv.set_velocity(1.5, -0.5)
    drv.wait(0.25)
    hz, v = drv.pointing
    assert hz == pytest.approx(A * 0.25 ** 2 / 2, abs=ROUND_OFF)  # Hz still accelerating at A
    ramp = 0.5 / A  # V reached its 0.5 rad/s after 1/6 s, then went on at speed
    assert v == pytest.approx(math.pi / 2 - (0.5 * ramp / 2 + 0.5 * (0.25 - ramp)), abs=ROUND_OFF)
    drv.wait(1.75)  # Hz reached 1.5 rad/s after 0.5 s: 0.375 rad, then 1.5 s at speed
    assert drv.pointing[0] == pytest.approx(0.375 + 1.5 * 1.5, abs=ROUND_OFF)
    assert drv.speeds == pytest.approx((1.5, -0.5))
    assert drv.stop() == pytest.approx(1.5 / A)  # the faster axis brakes longest
    assert drv.speeds == (0.0, 0.0)
    # a turn after velocity control starts from rest where the axes stopped
    here = drv.pointing
    seconds = drv.turn_to(here[0] + 0.3, here[1])
    assert seconds == pytest.approx(trapezoid_time(0.3), rel=ROUND_OFF)


def test_measurements_take_their_time_and_are_stamped():
    scene = rtsceres.Scene([("P", (0.0, 30.0, 0.0))])
    timing = MeasurementTiming("standard", frame_rate=10.0)
    drv = VirtualRTS.preset("ideal", scene=scene, dynamics=AxisDynamics(V, A), timing=timing)
    drv.wait(0.05)
    m = drv.measure("P")  # Hz 0 -> 0 and V pi/2 -> pi/2: no turn; then 2.4 s of EDM
    assert m.time == pytest.approx(0.05 + rtsceres.EDM_MODES["standard"].duration)
    drv.turn_to(0.5, math.pi / 2)
    m = drv.measure("P")
    assert m.time == pytest.approx(2.45 + 2 * trapezoid_time(0.5) + 2.4)
    assert m.hz == pytest.approx(0.0, abs=ROUND_OFF)
    before = drv.time
    img = drv.image_points()  # waits for the next frame at k / 10 s
    assert img.time == pytest.approx(math.ceil(before * 10.0 - FRAME_EPS) / 10.0) and img.time >= before
    assert img.names == ("P",)


def test_moving_targets_are_seen_where_they_are_at_the_frame():
    scene = rtsceres.Scene([("walker", lambda t: np.array([0.5 * t, 20.0, 0.0]))])
    drv = VirtualRTS.preset("ideal", scene=scene, timing=MeasurementTiming(frame_rate=4.0))
    drv.wait(1.1)
    img = drv.image_points()  # the frame at 1.25 s sees the walker at x = 0.625 m
    f = drv.camera.fu
    assert img.time == 1.25
    assert img.uv[0, 0] == pytest.approx(drv.camera.cu + f * 0.625 / 20.0, rel=ROUND_OFF)


def test_real_time_clock_paces_a_turn():
    drv = VirtualRTS.preset("ideal", dynamics=AxisDynamics(V, A), clock="real-time")
    start = time.monotonic()
    seconds = drv.turn_to(0.3, math.pi / 2)
    assert time.monotonic() - start >= seconds > 0.0
    assert drv.clock.real_time


def test_copies_have_their_own_clock_and_axes():
    drv = VirtualRTS.preset("ideal", dynamics=AxisDynamics(V, A))
    other = copy.copy(drv)
    drv.turn_to(1.0, 1.0)
    assert other.time == 0.0 and other.pointing == (0.0, math.pi / 2)
    noisy = drv.with_noise("survey")
    assert noisy.time == drv.time


def test_tracking_moves_the_instrument_clock():
    scene = rtsceres.Scene([("prism", lambda t: np.array([40 * math.sin(0.05 * t), 40 * math.cos(0.05 * t), 0.0]))])
    drv = VirtualRTS.preset("ideal", scene=scene, dynamics=AxisDynamics.typical())
    drv.wait(2.0)
    stream = rtsceres.track(drv, "prism", 3.0, 10.0)
    assert stream.t[0] == 2.0 and drv.time == pytest.approx(5.0)
    assert drv.speeds == (0.0, 0.0)
    assert drv.pointing[0] == pytest.approx(0.05 * 5.0, abs=AIMED)


def test_angles_are_read_where_the_axes_are_with_the_encoder_noise():
    noise = rtsceres.NoiseModel(angle_arcsec=1.0, seed=5)
    drv = VirtualRTS.preset("ideal", noise=noise).with_time(dynamics=AxisDynamics(V, A))
    drv.set_velocity(1.0, 0.0)
    drv.wait(1.0)  # 1/3 s of ramp (1/6 rad), then 2/3 s at 1 rad/s
    readings = np.array([drv.read_angles()[:2] for _ in range(2000)])
    assert drv.pointing[0] == pytest.approx(1.0 / 6.0 + 2.0 / 3.0, abs=ROUND_OFF)
    assert np.mean(readings[:, 0]) == pytest.approx(drv.pointing[0], abs=1e-6)  # 1" / sqrt(2000) = 1e-7 rad
    assert np.std(readings[:, 0]) == pytest.approx(math.radians(1 / 3600), rel=0.1)
    assert drv.read_angles().time == 1.0
    timed = VirtualRTS.preset("ideal").with_time(clock="real-time")
    assert timed.clock.real_time and timed.dynamics is None
