"""AUT, AUS and MOT procedures of the served instrument: positioning, ATR, search, lock and the
motor controller (only a motorised instrument has them: ``motorized=False`` leaves them
unavailable).

Positioning: ``AUT_MakePositioning(Hz, V, posmode, atrmode)`` (posmode `POSITION_MODES`: normal,
precise, fast; all stop the same way here) moves the motors to (Hz - o, V) (o the orientation
offset), ``AUT_ChangeFace`` to (phi + pi, 2 pi - theta), each within the simulator's positioning
tolerance (`rtsceres.geocom.instrument`; ``AUT_SetTol`` / ``AUT_ReadTol`` keep the client's
setting, which does not change where the simulated motors stop); ``AUT_CAM_PositToPixelCoord``
turns so that the crosshair looks where that pixel of the camera did (at the distance of
``CAM_OVC_SetActDistance``). Every motion clears the measured distance.

ATR (automatic target recognition): positioning with ATR (the request's flag or
``AUS_SetUserAtrState(1)``), ``AUT_FineAdjust``, ``AUT_Search`` and ``AUT_LockIn`` aim, with the
model's own ``aim`` in the current face, at the prism nearest the line of sight among those the
ATR sees (`rtsceres.geocom.atr`: the scene's prisms and point targets of kind prism, within
range, their apertures facing the instrument, nothing in front of them) whose aimed controls lie
within the window (ATR: `ATR_HALF_FIELD` in Hz and V; search: half the given width and height).
``AUT_FineAdjust(Hz range, V range)`` is the manual's: the prism in the ATR's field, and if there is
none a search in the given range (full widths, as ``AUT_Search``'s window; never less than the
ATR's field). None: AUT_NO_TARGET, the motors stay. The search programs (PowerSearch, the user
spiral of ``BAP_SearchTarget``, the fine-adjust mode) are `rtsceres.geocom.rpc_search`'s.
``AUT_LockIn`` then keeps following that prism, moving or not (`rtsceres.geocom.motion`);
``MOT_ReadLockStatus`` is 0 none / lost, 1 locked, 2 predicting. Without ATR (``atr=False``) ATR
requests answer NA.

Time (`rtsceres.geocom.motion`): the served simulator's axis dynamics and clock apply. With
dynamics positionings take the motors' time (paced by the wall clock with a real-time clock).
``MOT_StartController(1)`` / ``MOT_SetVelocity`` / ``MOT_StopController`` drive the axes at
constant speeds, with or without dynamics (without, the speeds apply at once and the axes move as
far as the instrument's clock runs: `rtsceres.geocom.motion`); errors: MOT_NOT_CONFIG without a
started controller, MOT_NOT_OCONST in another mode, MOT_BUSY when started twice, MOT_NOT_BUSY
stopping none.
"""

from __future__ import annotations

import math

import numpy as np

from rtsceres.geocom.angles import TWO_PI, wrap, wrap_pm
from rtsceres.geocom.atr import ATR_HALF_FIELD, find, sees
from rtsceres.geocom.codes import Reply
from rtsceres.geocom.codes import ReturnCode as RC
from rtsceres.geocom.motion import CONTROLLER_MODES, MAX_COMMANDED_SPEED
from rtsceres.geocom.rpc_camera import camera
from rtsceres.geocom.wire import ParamError

__all__ = ["rpcs", "ATR_HALF_FIELD", "POSITION_MODES", "aim_at", "find_prism", "check_search_window"]

#: AUT_POSMODE: 0 AUT_NORMAL, 1 AUT_PRECISE, 2 AUT_FAST (TM30/TS30 and later; the TPS1200
#: reference has only 0 and 1, TS/MS instruments accept all three: followed here). The mode
#: changes how long a real instrument takes to settle, not where it stops within its tolerance;
#: the simulated motors stop within the simulator's positioning tolerance in every mode.
POSITION_MODES = (0, 1, 2)


_MOTOR_ERRORS = {"busy": RC.MOT_BUSY, "not started": RC.MOT_NOT_CONFIG,
                 "not constant speed": RC.MOT_NOT_OCONST, "not busy": RC.MOT_NOT_BUSY}


def find_prism(s, half_hz: float, half_v: float) -> bool:
    """Aim `s` at the prism its ATR finds in the window (`rtsceres.geocom.atr`: in range, in view,
    nothing in front of it); False (motors unmoved) if there is none."""
    found = find(s, half_hz, half_v)
    if found is None:
        return False
    aim_at(s, *found)
    return True


def aim_at(s, phi: float, theta: float, name: str) -> None:
    """Aim `s` with its ATR at scene prism `name`, whose controls are (phi, theta) now: the motors
    end on the prism (on a moving one where it is when they have stopped)."""
    s._move(phi, theta, exact=True)  # ATR ends on the prism
    s._found = name
    target = s.scene[name]
    if target.moving:  # where the prism is when the motors have stopped: the ATR's last correction
        try:
            phi, theta, _ = s._model.aim(target.at(s._motion.time.now), tool=s._edm, face=s.face)
        except ValueError:
            return
        phi = s.phi + wrap_pm(float(phi) - s.phi)
        s._motion.time.place(s._motion.time.now, phi, float(theta))
        s.phi, s.theta = wrap(phi), wrap(float(theta))


def _atr(s) -> None:
    if not s.atr:
        raise Reply(RC.NA)
    if not find_prism(s, ATR_HALF_FIELD, ATR_HALF_FIELD):
        raise Reply(RC.AUT_NO_TARGET)


def check_search_window(width: float, height: float) -> None:
    """IVPARAM unless a search window's full width is within 0 .. 2 pi and height 0 .. pi."""
    if not (0.0 <= width <= TWO_PI and 0.0 <= height <= math.pi):
        raise ParamError("search window: width 0 .. 2 pi, height 0 .. pi")


def search_window(s, width: float, height: float) -> None:
    """Aim at the prism nearest the line of sight within the window of full width x height
    around it (at least the ATR's field); AUT_NO_TARGET if there is none (NA without ATR)."""
    if not s.atr:
        raise Reply(RC.NA)
    if not find_prism(s, max(0.5 * width, ATR_HALF_FIELD), max(0.5 * height, ATR_HALF_FIELD)):
        raise Reply(RC.AUT_NO_TARGET)


def _motor(error):
    """The reply to a motor controller request: OK, or the return code of `ServedMotion`'s error."""
    if error is not None:
        raise Reply(_MOTOR_ERRORS[error])
    return ()


def _check_modes(posmode, atrmode) -> None:
    if posmode not in POSITION_MODES or atrmode not in (0, 1):
        raise ParamError("position mode 0 (normal), 1 (precise) or 2 (fast); ATR mode 0 or 1")


def rpcs(s) -> dict:
    """{RPC number: (name, parameter signature, handler)} of the AUT, AUS and MOT procedures on
    the `ServedInstrument` s; none without motors."""
    if not s.motorized:
        return {}
    atr = s.atr  # the capability the instrument was served with

    def position(hz, v, posmode, atrmode, dummy):
        _check_modes(posmode, atrmode)
        s._move(hz - s.orientation, v)
        if atrmode or s.user_atr:
            _atr(s)
        return ()

    def change_face(posmode, atrmode, dummy):
        _check_modes(posmode, atrmode)
        s._move(s.phi + math.pi, TWO_PI - s.theta)
        if atrmode or s.user_atr:
            _atr(s)
        return ()

    def fine_adjust(width, height, dummy):
        check_search_window(width, height)
        search_window(s, width, height)  # the ATR's field, and beyond it the search range
        return ()

    def search(width, height, dummy):
        check_search_window(width, height)
        search_window(s, width, height)
        return ()

    def lock_in():
        if not s.user_lock:
            raise Reply(RC.NA)
        _atr(s)
        name, scene = s._found, s.scene
        O, _ = s._ray(s.phi, s.theta)   # the EDM origin moves by the instrument's eccentricities only
        s._motion.lock_in(scene, name, s._model, s._edm, s.face, s.phi, s.theta,
                          sees=lambda xyz: sees(scene, name, O, xyz))
        return ()

    def aim_pixel(cam, x, y):
        tool, intr = camera(s, cam)
        phi, theta = s.phi, s.theta
        p = np.asarray(s._model.backproject(phi, theta, x, y, s.camera_distance, tool=tool)).reshape(3)
        try:
            a = s._model.aim(p, tool=s._edm, face=s.face)
        except ValueError:
            raise Reply(RC.IVPARAM) from None
        s._move(float(a[0]), float(a[1]))
        return ()

    def user_state(name):
        def setter(on):
            if not atr:
                raise Reply(RC.NA)
            setattr(s, name, bool(on))
            if name == "user_lock" and not on:
                s._motion.release()
            return ()
        return setter

    def start_controller(mode):
        if mode not in CONTROLLER_MODES:
            raise ParamError(f"controller mode {mode}")
        return _motor(s._motion.start_controller(mode))

    def set_velocity(hz, v):
        if not (abs(hz) <= MAX_COMMANDED_SPEED and abs(v) <= MAX_COMMANDED_SPEED):
            raise ParamError("velocities within -pi .. pi rad/s")
        error = s._motion.set_velocity(hz, v, s.phi, s.theta)
        s._distance = None
        return _motor(error)

    def stop_controller(mode):
        if mode not in (0, 1):
            raise ParamError("stop mode 0 (normal) or 1 (cut-off)")
        error = s._motion.stop_controller()
        at_rest = s._motion.at_rest() if error is None else None  # where the axes braked to
        if at_rest is not None:
            s.phi, s.theta, s._distance = wrap(at_rest[0]), wrap(at_rest[1]), None
        return _motor(error)

    return {
        9027: ("AUT_MakePositioning", "ffiii", position),
        9028: ("AUT_ChangeFace", "iii", change_face),
        9037: ("AUT_FineAdjust", "ffi", fine_adjust),
        9029: ("AUT_Search", "ffi", search),
        9013: ("AUT_LockIn", "", lock_in),
        9007: ("AUT_SetTol", "ff", s.setter("tolerance", lambda hz, v: 0.0 < hz <= 0.1 and 0.0 < v <= 0.1,
                                            "positioning tolerance 0 .. 0.1 rad")),
        9008: ("AUT_ReadTol", "", lambda: s.tolerance),
        9011: ("AUT_SetTimeout", "ff", s.setter("timeout", lambda hz, v: 0.0 < hz <= 600.0 and 0.0 < v <= 600.0,
                                                "positioning timeout 0 .. 600 s")),
        9012: ("AUT_ReadTimeout", "", lambda: s.timeout),
        9081: ("AUT_CAM_PositToPixelCoord", "iff", aim_pixel),
        18005: ("AUS_SetUserAtrState", "b", user_state("user_atr")),
        18006: ("AUS_GetUserAtrState", "", lambda: (s.user_atr,)),
        18007: ("AUS_SetUserLockState", "b", user_state("user_lock")),
        18008: ("AUS_GetUserLockState", "", lambda: (s.user_lock,)),
        6021: ("MOT_ReadLockStatus", "", lambda: (s._motion.lock_status(),)),
        6001: ("MOT_StartController", "i", start_controller),
        6002: ("MOT_StopController", "i", stop_controller),
        6004: ("MOT_SetVelocity", "ff", set_velocity),
    }
