"""Time, motors and lock of a served instrument: positioning that takes its time, velocity control
(MOT_StartController / MOT_SetVelocity / MOT_StopController) and ATR lock (AUT_LockIn,
MOT_ReadLockStatus) that follows a moving prism.

A served simulator with axis ``dynamics`` positions along its axes' profiles; with a real-time
clock (``clock="real-time"``) a positioning's reply comes when the motors would be done, and
between requests the clock catches up with the wall, so axes under velocity control and a locked
instrument move on while the client is not asking. In virtual time the clock moves only by what
the requests take (positionings, and distance measurements with ``timing``): a client sees the
same answers in every run. Without dynamics positionings answer at once, as before.

Velocity control without dynamics: ``MOT_StartController(1)`` starts as on any motorised
instrument, and the axes run at the commanded speeds at once (no ramp: the motors of an
instrument without a dynamics model have no acceleration limit), phi(t) = phi0 + w_hz (t - t0),
theta(t) = theta0 + w_v (t - t0), from the set time t0 on the instrument's clock. So they move as
far as the clock does: with a real-time clock by the wall, with measurement ``timing`` by what the
measurements take, and in virtual time without timing not at all (nothing takes time there: the
axes stay where they are, and every reply is the same in every run). ``MOT_StopController``
stops them at once.

Lock: ``AUT_LockIn`` aims at the prism (ATR) and starts the lock-on loop of
`rtsceres.motion.tracking` (its default `LockOn`) on it; each request first runs the loop up to the
current time, so the axes follow the prism and ``MOT_ReadLockStatus`` reports 1 locked,
2 predicting or 0 (lost, or no lock).
"""

from __future__ import annotations

import math
from typing import Optional, Tuple

import numpy as np

from rtsceres.motion.axis_dynamics import AxisDynamics
from rtsceres.geocom.angles import wrap_pm
from rtsceres.motion.instrument_time import InstrumentTime
from rtsceres.motion.measurement_timing import EDM_MODES
from rtsceres.motion.tracking import LOCKED, LOST, LockOn, LockOnServo

__all__ = ["ServedMotion", "MOVE", "CONTROLLER_MODES", "MAX_COMMANDED_SPEED", "EDM_MODE_TIMES"]

#: MOT_StartController modes (MOT_MODE): 0 positioning, 1 constant speed, 2 manual, 3 lock,
#: 4 break, 7 terminate; velocities need 1 (MOVE).
CONTROLLER_MODES = (0, 1, 2, 3, 4, 7)
MOVE = 1
#: TMC_SetEdmMode's modes (GeoCOM EDM_MODE, TPS1100 on) with a time of their own: 3 single fast,
#: 6 continuous standard, 7 continuous dynamic, 8 continuous reflectorless, 9 continuous fast;
#: the others (2 single standard, ...) take the simulator's own EDM mode's time.
EDM_MODE_TIMES = {3: "fast", 6: "tracking", 7: "tracking", 8: "tracking", 9: "rapid_tracking"}
#: MOT_SetVelocity accepts speeds within +-pi rad/s (the GeoCOM reference's range).
MAX_COMMANDED_SPEED = math.pi


class ServedMotion:
    """The clock, axes, motor controller and lock of a served instrument (module docstring)."""

    def __init__(self, simulator, phi: float, theta: float):
        clock = getattr(simulator, "clock", None)
        self.time = InstrumentTime(phi, theta, dynamics=getattr(simulator, "dynamics", None),
                                   timing=getattr(simulator, "timing", None),
                                   clock=None if clock is None else clock.copy())
        self.controller: Optional[int] = None
        self.lock = LockOn()
        self._servo: Optional[LockOnServo] = None
        self._lock_target = None  # (scene, name, model, edm tool, face, t0)
        self._sees = None  # whether the ATR sees the prism at positions (N, 3)
        self._last_target: Tuple[float, float] = (0.0, 0.0)
        self._last_axes: Tuple[float, float] = (phi, theta)
        # velocity control without dynamics: (t0, phi0, theta0, w_hz, w_v), module docstring
        self._drift: Optional[Tuple[float, float, float, float, float]] = None
        self._rest: Optional[Tuple[float, float]] = None

    @property
    def timed(self) -> bool:
        return self.time.axes is not None

    # -- motors ----------------------------------------------------------------------------------

    def position(self, phi: float, theta: float) -> float:
        """A positioning (ends velocity control and lock); returns its seconds."""
        self.controller = None
        self._drift = None
        self.release()
        return self.time.position_to(phi, theta)

    def start_controller(self, mode: int) -> Optional[str]:
        """None if started, else the reason ("busy")."""
        if self.controller is not None:
            return "busy"
        self.controller, self._drift = mode, None
        return None

    def set_velocity(self, hz: float, v: float, phi: float, theta: float) -> Optional[str]:
        """Run the axes, now at (phi, theta), at (hz, v) rad/s; None, or the reason it cannot."""
        if self.controller is None:
            return "not started"
        if self.controller != MOVE:
            return "not constant speed"
        self.release()
        if self.timed:
            self.time.set_velocity(hz, v)
        else:
            self._drift = (self.time.now, phi, theta, float(hz), float(v))
        return None

    def stop_controller(self) -> Optional[str]:
        """Brake to rest (the reply waits for it); None, or "not busy" without a controller."""
        if self.controller is None:
            return "not busy"
        self.controller = None
        self._rest = self._drifted() if self._drift is not None else None
        self._drift = None
        self.time.stop()
        return None

    def _drifted(self) -> Tuple[float, float]:
        """Where velocity control without dynamics has taken the axes by now (unwrapped rad)."""
        t0, phi0, theta0, w_hz, w_v = self._drift
        dt = self.time.now - t0
        return phi0 + w_hz * dt, theta0 + w_v * dt

    def at_rest(self) -> Optional[Tuple[float, float]]:
        """Where the axes came to rest after `stop_controller` (unwrapped rad), None if they were
        not moving."""
        at = self.time.pointing()
        return self._rest if at is None else at

    def measurement(self, tracking: bool, edm_mode: int) -> None:
        """A distance measurement's time (with timing): by the GeoCOM EDM mode (`EDM_MODE_TIMES`),
        a tracking read's by the tracking mode, else the simulator's own EDM mode's."""
        if self.time.timing is None:
            return
        name = EDM_MODE_TIMES.get(edm_mode)
        if tracking:
            name = "rapid_tracking" if name == "rapid_tracking" else "tracking"
        self.time.wait(self.time.edm_duration() if name is None else EDM_MODES[name].duration)

    # -- lock ------------------------------------------------------------------------------------

    def lock_in(self, scene, name: str, model, edm_tool: str, face: int, phi: float, theta: float,
                sees=None) -> None:
        """Start the lock-on loop on scene target `name`, the axes on it at (phi, theta); `sees`:
        (N, 3) positions -> (N,) bools, whether the ATR sees the prism there (None: always)."""
        now = self.time.now
        h = 1.0 / self.lock.servo_rate
        target = scene[name]
        rates = (0.0, 0.0)
        if target.moving:  # locked in already following it: its angular rate over one tick
            a = model.aim(np.array([target.at(now), target.at(now + h)]), tool=edm_tool, face=face)
            rates = (wrap_pm(float(a[0][1] - a[0][0])) / h, float(a[1][1] - a[1][0]) / h)
        dyn = self.time.dynamics or (AxisDynamics.typical(), AxisDynamics.typical())
        speed = min(self.lock.max_speed, dyn[0].max_speed, dyn[1].max_speed)
        accel = min(dyn[0].max_acceleration, dyn[1].max_acceleration)
        self.controller, self._drift = None, None
        self._servo = LockOnServo(self.lock, speed, accel, phi, theta, *rates)
        self._lock_target = (scene, name, model, edm_tool, face, now)
        self._sees = sees
        self._last_target = self._last_axes = (phi, theta)

    def release(self) -> None:
        self._servo, self._lock_target, self._sees = None, None, None

    def lock_status(self) -> int:
        return 0 if self._servo is None else int(self._servo.state)

    def locked_on(self) -> Optional[str]:
        """The name of the target the lock holds in view now (state LOCKED), else None."""
        if self._servo is None or self._servo.state != LOCKED:
            return None
        return self._lock_target[1]

    def sync(self) -> Optional[Tuple[float, float]]:
        """Catch the clock up (real time) and run the lock up to now; the axes' controls if they
        may have moved (velocity control or lock), else None."""
        now = self.time.clock.catch_up()
        if self._servo is not None:
            return self._run_lock(now)
        if self.controller == MOVE:
            return self._drifted() if self._drift is not None else self.time.pointing()
        return None

    def _run_lock(self, now: float) -> Tuple[float, float]:
        servo = self._servo
        scene, name, model, tool, face, t0 = self._lock_target
        last = int(math.floor((now - t0) * self.lock.servo_rate + 1e-9))
        if last < servo.ticks:  # no tick since the last request
            return self._last_axes
        ticks = t0 + np.arange(servo.ticks, last + 1) / self.lock.servo_rate
        target = scene[name]
        xyz = target.at(ticks) if target.moving else np.tile(target.xyz, (ticks.size, 1))
        try:
            phi, theta, _ = model.aim(xyz, tool=tool, face=face)
        except ValueError:  # the prism went where it cannot be aimed at: the lock is lost
            servo.state = LOST
            return servo.ph, servo.pv
        phi = np.unwrap(np.concatenate([[self._last_target[0]], np.asarray(phi, dtype=float)]))[1:]
        theta = np.unwrap(np.concatenate([[self._last_target[1]], np.asarray(theta, dtype=float)]))[1:]
        self._last_target = (float(phi[-1]), float(theta[-1]))
        visible = None if self._sees is None else self._sees(xyz).tolist()
        out_h, out_v, _, _ = servo.run(phi.tolist(), theta.tolist(), np.abs(np.sin(theta)).tolist(), visible)
        self._last_axes = (out_h[-1], out_v[-1])
        self.time.place(now, out_h[-1], out_v[-1])
        return self._last_axes

