"""TMC, BAP and EDM measurement procedures of the served instrument: angles, distances,
coordinates and their corrections.

Distances
---------
The EDM ray at the true pointing is the model's EDM tool axis: origin O and unit direction z of
``tool_pose("edm", phi, theta)``. A measurement is the return of what that beam meets first in
the scene (`rtsceres.scene.beam.edm_return`, at the instrument's time): in prism mode (target
type 0) a prism whose aperture it crosses, read D + (setting - constant), or a point target of
kind "prism" within `BEAM_RADIUS` of it, read |P - O| + setting; in reflectorless mode (target
type 1) the first surface whose return is strong enough, a point target of kind "reflectorless",
or a prism's aperture; never anything behind a surface. The slope distance is then
D (1 + ppm 1e-6) + the constants (the simulated air is the reference atmosphere: the corrections
a user sets act as on a real instrument, right or wrong), with the EDM noise of the mode
(reflectorless: `REFLECTORLESS_NOISE_FACTOR` times the prism EDM's a + b ppm). Nothing there:
angle RPCs answer TMC_ANGLE_OK with the angles and a zero distance, coordinate RPCs
TMC_DIST_ERROR, each with its reason in the log.

Corrections: ``TMC_SetAtmCorr(lambda, pressure, dry, wet temperature)`` sets the atmospheric ppm
by the IAG formula with Leica's reference atmosphere (`rtsceres.geocom.atmosphere`) at the
instrument's own carrier wavelength (`CARRIER_WAVELENGTH`; the manual: lambda is the instrument's
constant, a client reads it with ``TMC_GetAtmCorr``, and the one it sends is not taken), which
``TMC_GetAtmPpm`` reads and every distance applies; ``TMC_SetAtmPpm`` sets the ppm itself (the
later of the two wins; until either, 0). ``BAP_SetPrismType`` sets the prism constant of that
type (`rtsceres.geocom.prism_types`: Leica's constants; a user type keeps the constant set last),
which ``TMC_GetPrismCorr`` reads and ``TMC_SetPrismCorr`` overrides.

Target type, programs and EDM modes agree as on an instrument: ``BAP_SetTargetType`` switches
the measurement program to its counterpart of the other type, ``BAP_SetMeasPrg``
(`MEASUREMENT_PROGRAMS`) sets the target type and the EDM mode, and ``TMC_SetEdmMode`` to a
reflectorless mode (`REFLECTORLESS_EDM_MODES`) sets target type 1, to any other mode 0.

Lock mode: while the lock holds its prism in view (``MOT_ReadLockStatus`` 1), the instrument
measures continuously, as real instruments do: angle readings are the controls that aim at the
prism at the instrument's time (the axes corrected by the ATR's offset of the prism from the
crosshair) plus the encoder noise, and every measuring RPC measures the distance along that
direction anew (taking the tracking measurement's time), without ``TMC_DoMeasure``.

Time stamps: ``TMC_GetAngle1``'s angle and inclination times, ``TMC_GetFullMeas``' distance time
and ``TMC_GetCoordinate``'s coordinate times are the instrument's clock in integer milliseconds
(the simulator's time, scene time 0 where its clock started); a measurement is taken at its
stamp's instant.

A measured distance belongs to the pointing it was measured at: ``TMC_DoMeasure`` (1 distance,
6 do-measure) measures and keeps it, ``TMC_SetHandDist(d, offset)`` sets it by hand, tracking
(2, 8, 10) measures anew at every read, ``TMC_DoMeasure(3)`` clears it, and every motion clears
it. ``TMC_QuickDist`` and ``BAP_MeasDistanceAngle`` measure at once. With measurement timing a
distance measurement takes its EDM mode's time (``TMC_SetEdmMode`` 3 fast, 6-9 continuous:
`rtsceres.geocom.motion.EDM_MODE_TIMES`; tracking reads the tracking mode's), and the targets on
trajectories are where they are at the instrument's time.

Everything here is measured at the true pointing (``s.phi``, ``s.theta``: where the motors
stopped) and only the angles reported carry the reading noise (`rtsceres.geocom.instrument`,
"Pointing, readings and points").

Coordinates (``TMC_GetCoordinate``, ``TMC_GetSimpleCoord``)
----------------------------------------------------------
The manual's reduction E = E0 + D sin V sin Hz, N = N0 + D sin V cos Hz, H = H0 + hi + D cos V
- ht, done on the instrument's *true* EDM ray instead of the ideal sphere: with p = O + D z in the
model's reference frame (the instrument centre at the origin, x East, y North, z Up),

    (E, N, H) = (E0, N0, H0 + hi) + R(o) p - (0, 0, ht) (+ the hand distance's height offset)

where R(o) turns azimuths clockwise by o (E' = E cos o + N sin o, N' = -E sin o + N cos o). For
the ideal instrument this is the manual's formula; for any model it is F_EDM(phi, theta, D) in the
station's frame, so a client that sets the station to the origin, the heights to zero and a hand
distance d reads F_EDM(phi, theta, d) of the model exactly (what `GeoComRTS` does).
"""

from __future__ import annotations

from typing import Optional, Tuple

import numpy as np

from rtsceres.geocom.angles import wrap
from rtsceres.geocom.atmosphere import atmospheric_ppm
from rtsceres.geocom.prism_types import PRISM_TYPES, constant_of
from rtsceres.geocom.codes import ReturnCode as RC
from rtsceres.geocom.reasons import refused
from rtsceres.geocom.wire import ParamError
from rtsceres.scene.beam import POINT_TARGET_RADIUS, BeamReturn, edm_return

__all__ = ["rpcs", "CARRIER_WAVELENGTH", "BEAM_RADIUS", "REFLECTORLESS_EDM_MODES", "MEASUREMENT_PROGRAMS", "REFLECTORLESS_NOISE_FACTOR"]

#: The EDM's carrier wavelength (m): 658 nm, TPS1200 and TS instruments' (TMC_GetAtmCorr's lambda).
CARRIER_WAVELENGTH = 0.658e-6
#: A point target within this distance (m) of the EDM ray reflects it
#: (`rtsceres.scene.beam.POINT_TARGET_RADIUS`: half the 63 mm aperture of a round prism).
BEAM_RADIUS = POINT_TARGET_RADIUS
#: TMC_SetEdmMode's reflectorless modes (GeoCOM EDM_MODE): 5 single short range (RL), 8
#: continuous reflectorless, 11 average short range (RL); every other mode measures to a reflector.
REFLECTORLESS_EDM_MODES = (5, 8, 11)
#: BAP_SetMeasPrg's programs (BAP_USER_MEASPRG) -> (target type: 0 reflector / 1 reflectorless,
#: the EDM mode they set).
MEASUREMENT_PROGRAMS = {
    0: (0, 2),    # single, reflector, standard
    1: (0, 3),    # single, reflector, fast
    2: (0, 4),    # single, reflector, long range
    3: (1, 5),    # single, reflectorless
    4: (0, 6),    # continuous, reflector, standard
    5: (0, 9),    # continuous, reflector, fast
    6: (1, 8),    # continuous, reflectorless
    7: (0, 10),   # average, reflector, standard
    8: (0, 12),   # average, reflector, long range
    9: (1, 11),   # average, reflectorless
    10: (0, 7),   # continuous, reflector, synchro (dynamic)
    11: (0, 13),  # single, reflector, precise
}
#: BAP_SetTargetType turns the program into its counterpart of the other target type.
_COUNTERPART = {0: 3, 1: 3, 2: 3, 11: 3, 4: 6, 5: 6, 10: 6, 7: 9, 8: 9, 3: 0, 6: 4, 9: 7}
#: The reflectorless EDM's noise is this times the prism EDM's (a and b ppm alike): 2 mm + 2 ppm
#: against 1 mm + 1.5 ppm on current instruments' datasheets, rounded to a factor of 2.
REFLECTORLESS_NOISE_FACTOR = 2.0


def _beam(s, phi: float, theta: float, t: float, *, reflectorless: Optional[bool] = None) -> Optional[BeamReturn]:
    """What the EDM beam of `s` at (phi, theta) returns from at time t (`rtsceres.scene.beam`)."""
    O, z = s._ray(phi, theta)
    rl = s.reflectorless if reflectorless is None else reflectorless
    return edm_return(s.scene, O, z, t, reflectorless=rl, prism_constant=s.prism_constant)


def hit(s, phi: float, theta: float) -> Optional[float]:
    """The geometric distance to what the beam of `s` at (phi, theta) returns from now, or None."""
    ret = _beam(s, phi, theta, s._motion.time.now)
    return None if ret is None else ret.geometric


def _reading(s, ret: BeamReturn, reflectorless: bool) -> float:
    """The corrected distance of a return (atmosphere's ppm, constants), with the mode's EDM noise."""
    return s._edm_noise(ret.geometric * (1.0 + 1e-6 * s.ppm) + ret.correction,
                        REFLECTORLESS_NOISE_FACTOR if reflectorless else 1.0)


def lock_fix(s) -> Optional[Tuple[float, float, int]]:
    """While the lock holds its prism in view: (phi, theta, stamp) -- the controls that aim at the
    prism at the instrument's time (the axes corrected by the ATR's offset of the prism from the
    crosshair) and that time's stamp (ms) -- else None."""
    name = s._motion.locked_on()
    if name is None:
        return None
    stamp = s.stamp()
    xyz = s.scene[name].at(stamp / 1000.0)
    try:
        phi, theta, _ = s._model.aim(np.asarray(xyz, dtype=float), tool=s._edm, face=s.face)
    except ValueError:
        return None
    return float(phi), float(theta), stamp


def _lock_measure(s) -> Optional[Tuple[float, float, float, int]]:
    """Lock mode measures continuously: (phi, theta, distance, stamp) along the ATR-corrected beam
    (taking the tracking measurement's time), or None (the lock does not hold it, or the beam
    meets something else)."""
    if s._motion.locked_on() is None:
        return None
    s._motion.measurement(True, s.edm_mode)
    fix = lock_fix(s)
    if fix is None:
        return None
    phi, theta, stamp = fix
    ret = _beam(s, phi, theta, stamp / 1000.0, reflectorless=False)
    if ret is None:
        return None
    return phi, theta, _reading(s, ret, False), stamp


def _measure_now(s, phi: float, theta: float) -> Optional[float]:
    """A distance measured now (corrected, with the EDM noise), taking its time; None: no return."""
    s._motion.measurement(s._tracking, s.edm_mode)
    rl = s.reflectorless
    ret = _beam(s, phi, theta, s.stamp() / 1000.0, reflectorless=rl)
    if ret is None:
        s._miss = ("nothing along the reflectorless EDM's beam returned it (no surface with enough return "
                   "within range, no target)" if rl else
                   "no prism in the EDM's beam (prism mode; a surface returns only in reflectorless mode: "
                   "BAP_SetTargetType 1)")
        return None
    return _reading(s, ret, rl)


def _measure_and_keep(s, phi: float, theta: float) -> Optional[float]:
    """`_measure_now`, kept as the distance of the pointing (or cleared: nothing in the beam)."""
    d = _measure_now(s, phi, theta)
    s._distance = None if d is None else (d, 0.0, False, s.stamp())
    return d


def _current_distance(s, phi: float, theta: float) -> Optional[Tuple[float, float, bool, int]]:
    """(slope distance, height offset, by hand, time stamp ms) at the pointing: measured anew when
    tracking."""
    if s._tracking:
        d = _measure_now(s, phi, theta)
        return None if d is None else (d, 0.0, False, s.stamp())
    return s._distance


def _measurement(s, read: bool = True):
    """(Hz, V, (distance, height offset) or None, stamp ms, (phi, theta) of the beam) of a
    measuring request: lock mode's ATR-corrected continuous measurement, else the readings at the
    pointing and its distance (held, or measured anew when tracking); Hz, V None unless `read`."""
    locked = _lock_measure(s)
    if locked is not None:
        phi, theta, d, stamp = locked
        hz, v = s._read(phi, theta) if read else (None, None)
        return hz, v, (d, 0.0), stamp, (phi, theta)
    hz, v = s._read() if read else (None, None)
    s._miss = "no distance at this pointing: measure first (TMC_DoMeasure, TMC_QuickDist) or track"
    held = _current_distance(s, s.phi, s.theta)
    if held is None:
        return hz, v, None, s.stamp(), (s.phi, s.theta)
    return hz, v, held[:2], held[3], (s.phi, s.theta)


def _angles(s) -> Tuple[float, float, int]:
    """Hz, V and their stamp: ATR-corrected while the lock holds its prism, else at the pointing."""
    fix = lock_fix(s)
    if fix is not None:
        return s._read(fix[0], fix[1]) + (fix[2],)
    return s._read() + (s.stamp(),)


def rpcs(s) -> dict:
    """{RPC number: (name, parameter signature, handler)} of the TMC, BAP measurement and EDM
    procedures on the `ServedInstrument` s."""

    def angles_only():
        hz, v, _ = _angles(s)
        return hz, v

    def simple_mea(wait, mode):
        hz, v, held, _, _ = _measurement(s)
        if held is None:
            raise refused(RC.TMC_ANGLE_OK, s._miss, (hz, v, 0.0))
        return hz, v, held[0]

    def coordinate():
        _, _, held, stamp, (phi, theta) = _measurement(s, read=False)
        if held is None:
            raise refused(RC.TMC_DIST_ERROR, s._miss)
        d, offset = held
        O, z = s._ray(phi, theta)  # the beam at the true pointing (lock: the ATR-corrected one)
        p = s._point_noise(s._to_station(O + d * z))
        c = (float(p[0]), float(p[1]), float(p[2] - s.target_height + offset), stamp)
        return c + c   # the coordinate and the continuous one: the same measurement

    def full_mea(wait, mode):
        hz, v, held, stamp, _ = _measurement(s)
        acc = s._noise.angle if s._noise is not None else 0.0
        if held is None:
            raise refused(RC.TMC_ANGLE_OK, s._miss, (hz, v, acc, 0.0, 0.0, 0.0, 0.0, 0))
        return hz, v, acc, 0.0, 0.0, 0.0, held[0], stamp

    def angle1(mode):
        hz, v, stamp = _angles(s)
        acc = s._noise.angle if s._noise is not None else 0.0
        return hz, v, acc, stamp, 0.0, 0.0, acc, stamp, s.face - 1

    def quick_dist():
        locked = _lock_measure(s)
        if locked is not None:
            hz, v = s._read(locked[0], locked[1])
            return hz, v, locked[2]
        hz, v = s._read()
        d = _measure_and_keep(s, s.phi, s.theta)
        if d is None:
            raise refused(RC.TMC_ANGLE_OK, s._miss, (hz, v, 0.0))
        return hz, v, d

    def meas_distance_angle(program):
        if program not in range(7):
            raise ParamError(f"measurement program {program}")
        if program in (2, 3, 4):
            locked = _lock_measure(s)
            if locked is not None:
                hz, v = s._read(locked[0], locked[1])
                return hz, v, locked[2], program
        hz, v = s._read()
        if program in (2, 3, 4):
            d = _measure_and_keep(s, s.phi, s.theta)
            if d is None:
                raise refused(RC.TMC_ANGLE_OK, s._miss, (hz, v, 0.0, program))
            return hz, v, d, program
        return hz, v, 0.0, program

    def do_measure(cmd, mode):
        if cmd not in (0, 1, 2, 3, 4, 6, 8, 10, 11):
            raise ParamError(f"TMC_DoMeasure command {cmd}")
        if cmd in (1, 6):
            s._tracking = False
            _measure_and_keep(s, s.phi, s.theta)
        elif cmd in (2, 8, 10):
            s._tracking = True
        elif cmd == 3:
            s._tracking, s._distance = False, None
        elif cmd == 0:
            s._tracking = False
        return ()

    def hand_dist(d, offset, mode):
        if not 0.0 <= d <= 1e5 or abs(offset) > 1e4:
            raise ParamError("hand distance must be 0 .. 100 km, the height offset within 10 km")
        s._tracking = False
        s._distance = (d, offset, True, s.stamp())
        return ()

    def set_station(e0, n0, h0, hi):
        if max(abs(e0), abs(n0), abs(h0)) > 1e8 or abs(hi) > 1e3:
            raise ParamError("station coordinates beyond 1e8 m or instrument height beyond 1 km")
        s.station, s.instrument_height = (e0, n0, h0), hi
        return ()

    def set_orientation(hz):
        s.orientation = wrap(hz - s.phi)
        s._distance = None
        return ()

    def set_edm_mode(mode):
        if mode not in range(15):
            raise ParamError(f"EDM mode {mode}: 0 .. 14 (GeoCOM EDM_MODE)")
        s.edm_mode = mode
        if mode != 0:  # 0: not used; a reflectorless mode measures without reflector, every other with one
            s.target_type = 1 if mode in REFLECTORLESS_EDM_MODES else 0
        return ()

    def set_target_type(kind):
        if kind not in (0, 1):
            raise ParamError("target type 0 (reflector) or 1 (reflectorless)")
        if kind != s.target_type:
            set_program(_COUNTERPART[s.measurement_program])
        return ()

    def set_program(program):
        if program not in MEASUREMENT_PROGRAMS:
            raise ParamError(f"measurement program {program}: 0 .. {max(MEASUREMENT_PROGRAMS)} (BAP_USER_MEASPRG)")
        s.measurement_program = program
        s.target_type, s.edm_mode = MEASUREMENT_PROGRAMS[program]
        return ()

    def set_atmosphere(wavelength, pressure, dry, wet):
        # the wavelength is the instrument's own carrier (the manual: constant, read it with
        # TMC_GetAtmCorr): kept, whatever the client sends (geocompy sends 6 decimals of it, 1e-6)
        if not (0.0 < pressure < 2000.0 and -100.0 < dry < 100.0 and -100.0 < wet < 100.0):
            raise ParamError("atmosphere out of range (pressure hPa, temperatures degC)")
        carrier = s.atmosphere[0]
        try:
            ppm = atmospheric_ppm(carrier, pressure, dry, wet)
        except ValueError as error:
            raise ParamError(str(error)) from None
        s.atmosphere, s.ppm = (carrier, pressure, dry, wet), ppm
        return ()

    def set_prism_type(kind):
        if kind not in PRISM_TYPES:
            raise ParamError(f"prism type {kind}: 0 .. {max(PRISM_TYPES)} (BAP_PRISMTYPE)")
        s.prism_type, s.prism_constant = kind, constant_of(kind, s.prism_constant)
        return ()

    def laser_pointer(on):
        s.laser_pointer = bool(on)
        return ()

    return {
        2003: ("TMC_GetAngle1", "i", angle1),
        2107: ("TMC_GetAngle5", "i", lambda mode: angles_only()),
        2108: ("TMC_GetSimpleMea", "ii", simple_mea),
        2167: ("TMC_GetFullMeas", "ii", full_mea),
        2117: ("TMC_QuickDist", "", quick_dist),
        2008: ("TMC_DoMeasure", "ii", do_measure),
        2082: ("TMC_GetCoordinate", "ii", lambda w, m: coordinate()),
        2116: ("TMC_GetSimpleCoord", "ii", lambda w, m: coordinate()[:3]),
        2026: ("TMC_GetFace", "", lambda: (s.face - 1,)),
        2009: ("TMC_GetStation", "", lambda: s.station + (s.instrument_height,)),
        2010: ("TMC_SetStation", "ffff", set_station),
        2011: ("TMC_GetHeight", "", lambda: (s.target_height,)),
        2012: ("TMC_SetHeight", "f", s.setter("target_height", lambda ht: abs(ht) <= 1e3, "target height beyond 1 km")),
        2113: ("TMC_SetOrientation", "f", set_orientation),
        2019: ("TMC_SetHandDist", "ffi", hand_dist),
        2006: ("TMC_SetInclineSwitch", "i", s.choice("incline_switch", (0, 1))),
        2007: ("TMC_GetInclineSwitch", "", lambda: (s.incline_switch,)),
        2020: ("TMC_SetEdmMode", "i", set_edm_mode),
        2021: ("TMC_GetEdmMode", "", lambda: (s.edm_mode,)),
        2023: ("TMC_GetPrismCorr", "", lambda: (s.prism_constant,)),
        2024: ("TMC_SetPrismCorr", "f", s.setter("prism_constant", lambda c: abs(c) <= 1.0,
                                                 "prism constant beyond 1 m (millimetres passed as metres?)")),
        2028: ("TMC_SetAtmCorr", "ffff", set_atmosphere),
        2029: ("TMC_GetAtmCorr", "", lambda: s.atmosphere),
        2148: ("TMC_SetAtmPpm", "f", s.setter("ppm", lambda ppm: abs(ppm) <= 1e4, "ppm beyond 10000")),
        2151: ("TMC_GetAtmPpm", "", lambda: (s.ppm,)),
        2022: ("TMC_GetSignal", "", lambda: (80.0 if hit(s, s.phi, s.theta) is not None else 0.0, 0)),
        17017: ("BAP_MeasDistanceAngle", "i", meas_distance_angle),
        17021: ("BAP_SetTargetType", "i", set_target_type),
        17019: ("BAP_SetMeasPrg", "i", set_program),
        17018: ("BAP_GetMeasPrg", "", lambda: (s.measurement_program,)),
        17022: ("BAP_GetTargetType", "", lambda: (s.target_type,)),
        17008: ("BAP_SetPrismType", "i", set_prism_type),
        17009: ("BAP_GetPrismType", "", lambda: (s.prism_type,)),
        1004: ("EDM_Laserpointer", "b", laser_pointer),
    }
