"""The instrument a GeoCOM server serves: its state and the RPC handlers.

`ServedInstrument` wraps any simulator of the package: a `rtsceres.VirtualRTS` (served through
its exact model ``truth``), a `rtsceres.ModelRTS` (its ``model``) or a bare
`rtsceres.KinematicModel`, with the simulator's `Scene` of targets and its `NoiseModel`. One
state, one lock: requests from all clients are executed one at a time, as on a real instrument.
Positioning answers at once unless the simulator has axis dynamics; then it takes the motors'
time, paced by the wall clock with a real-time clock (`rtsceres.geocom.motion`: velocity control,
lock on moving prisms).

Readings and controls
---------------------
The controls (phi, theta) are where the motors are. The instrument reads Hz = phi + o (mod 2 pi),
o the orientation offset (``TMC_SetOrientation(Hz)`` makes the current reading Hz), and V = theta:
face I for V in [0, pi), face II for [pi, 2 pi) (the package's conventions: ``change_face`` is
(phi + pi, 2 pi - theta)). ``AUT_MakePositioning(Hz, V)`` moves the motors to
(Hz - o, V) exactly; a client that rounds its angles (geocompy sends 6 decimals) lands on the
rounded angles, which the readings then report in full precision.

Distances
---------
The EDM ray at the controls is the model's EDM tool axis: origin O and unit direction z of
``tool_pose("edm", phi, theta)``. A measurement hits the nearest scene target of the kind the
target type selects (``BAP_SetTargetType``: 0 reflector -> "prism" targets, 1 reflectorless ->
"reflectorless" targets) that lies in front of O within `BEAM_RADIUS` of the ray; its slope
distance is D = |P - O| (1 + ppm 1e-6) + prism constant (the scene's prisms have constant 0 and
the simulated air is the reference atmosphere: the corrections a user sets act as on a real
instrument, right or wrong). Nothing there: angle RPCs answer TMC_ANGLE_OK with the angles and a
zero distance, coordinate RPCs TMC_DIST_ERROR.

A measured distance belongs to the pointing it was measured at: ``TMC_DoMeasure`` (1 distance,
6 do-measure) measures and keeps it, ``TMC_SetHandDist(d, offset)`` sets it by hand, tracking
(2, 8, 10) measures anew at every read, ``TMC_DoMeasure(3)`` clears it, and every motion clears
it. ``TMC_QuickDist`` and ``BAP_MeasDistanceAngle`` measure at once.

ATR (automatic target recognition): positioning with ATR (the request's flag or
``AUS_SetUserAtrState(1)``), ``AUT_FineAdjust``, ``AUT_Search``, ``BAP_SearchTarget`` and
``AUT_LockIn`` aim, with the model's own ``aim`` in the current face, at the prism nearest the line
of sight among those whose aimed controls lie within the window (ATR: `ATR_HALF_FIELD` in Hz and
V; search: half the given width and height). None: AUT_NO_TARGET, the motors stay.
``AUT_LockIn`` then keeps following that prism, moving or not (`rtsceres.geocom.motion`);
``MOT_ReadLockStatus`` is 0 none / lost, 1 locked, 2 predicting.

Time (`rtsceres.geocom.motion`): the served simulator's axis dynamics, measurement timing and
clock apply. With dynamics positionings take the motors' time (paced by the wall clock with a
real-time clock) and ``MOT_StartController(1)`` / ``MOT_SetVelocity`` / ``MOT_StopController``
drive the axes at constant speeds (errors: MOT_NOT_CONFIG without a started controller,
MOT_NOT_OCONST in another mode, MOT_BUSY when started twice, MOT_NOT_BUSY stopping none; NA
without dynamics); with timing a distance measurement takes its EDM mode's time (``TMC_SetEdmMode``
3 fast, 6-9 continuous: `EDM_MODE_TIMES`; tracking reads the tracking mode's); targets on trajectories are where they are at the instrument's time.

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

Camera
------
Both camera ids (0 overview, 1 telescope) are the model's camera tool; ``CAM_SetZoomFactor``
z in {1, 2, 4, 8} selects zoom level log2(z) + 1 ("cam@zoomk" tools of a model with zoom levels).
Interior orientation (``CAM_OVC_ReadInterOrient``): principal point (cu, cv) [px], focal length
f = fu * `PIXEL_SIZE` [m], pixel size `PIXEL_SIZE` [m/px]; it expresses square pixels only, so a
camera with fu != fv or a skew answers NA. Exterior orientation (``CAM_OVC_ReadExterOrient``) at
the current controls, in the station frame: the camera centre relative to the instrument centre
(E0, N0, H0 + hi), x, y, z [m], and yaw, pitch, roll [rad] with

    R = Rz(yaw) Ry(pitch) Rx(roll)

(`rtsceres.euler_zyx_to_rotation(roll, pitch, yaw)`), whose columns are the camera axes (x along
image u, y along image v, z the principal ray) in (E, N, H). The point at ray length d on the view
ray of pixel (u, v) is then C + d R normalize([(u - cu) / fu, (v - cv) / fu, 1]).
``CAM_GetCamPos`` is that centre, ``CAM_GetCamViewingDir(d)`` d times the principal ray,
``CAM_GetCameraFoV`` 2 atan(W / 2 fu), 2 atan(H / 2 fv), ``CAM_AF_GetChipWindowSize`` the image
size W, H [px]; ``CAM_OVC_GetActCameraCentre`` / ``CAM_OAC_GetCrossHairPos`` the pixel of the EDM
point at the distance of ``CAM_OVC_SetActDistance`` (default 10 m); ``AUT_CAM_PositToPixelCoord``
turns so that the crosshair looks where that pixel did (at that distance). ``CAM_TakeImage``
writes a PGM image of the scene's visible targets into the server's output directory, named
``<name>_<number>.pgm`` after ``CAM_SetActualImageName`` (a file name: letters, digits, ``._-``,
never a path); without an output directory it answers NA.

Noise
-----
From the simulator's `NoiseModel` (its seed): every reading gets the encoder error on the
pointing, distances the EDM error (a + b ppm) and gross errors, points the coordinate error, then
the quantisation. Noise-free simulators answer exactly.

Parameters of the wrong count or type, or out of range: RC IVPARAM. Unknown procedures: RC_COM
COM_PROC_UNAVAIL. Without motors (``motorized=False``) the AUT, AUS, MOT and BAP search procedures
are unavailable; without ATR (``atr=False``) ATR requests answer NA; without camera intrinsics the
CAM procedures answer NA.
"""

from __future__ import annotations

import datetime
import math
import os
import re
import threading
from typing import Callable, Dict, Optional, Tuple

import numpy as np

from rtsceres._core import CameraIntrinsics, KinematicModel, euler_zyx_to_rotation, rotation_to_euler_zyx
from rtsceres.geocom.codes import ReturnCode as RC
from rtsceres.geocom.motion import CONTROLLER_MODES, MAX_COMMANDED_SPEED, ServedMotion
from rtsceres.geocom.wire import Byte, ParamError, WireError, format_reply, parse_params, parse_request
from rtsceres.scene import Scene

__all__ = ["ServedInstrument", "BEAM_RADIUS", "ATR_HALF_FIELD", "PIXEL_SIZE"]

#: A target within this distance (m) of the EDM ray reflects it: half the 63 mm aperture of a
#: round prism (the beam itself is narrower).
BEAM_RADIUS = 0.0315
#: Half the ATR field of view (rad), in Hz and in V: about 0.75 degrees, as on current instruments.
ATR_HALF_FIELD = math.radians(0.75)
#: Pixel size (m/px) of the served camera's sensor: the interior orientation's focal length in
#: metres is fu times this.
PIXEL_SIZE = 1.4e-6
#: Default distance (m) of the crosshair's EDM point (CAM_OVC_SetActDistance).
DEFAULT_CAMERA_DISTANCE = 10.0
#: Largest image CAM_TakeImage writes (pixels).
MAX_IMAGE_PIXELS = 4096 * 4096
_FILE_NAME = re.compile(r"[A-Za-z0-9_-][A-Za-z0-9._-]{0,63}")
_TWO_PI = 2.0 * math.pi
_ZOOM_FACTORS = (1, 2, 4, 8)
_DEVICE_CLASS = 600  # a TS1x-class total station (geocompy DeviceClass.CLASS_TS1X_1)
_CAP_MOTORIZED, _CAP_ATR, _CAP_POINTER, _CAP_REFLECTORLESS = 0x4, 0x8, 0x200, 0x400


def _wrap(x: float) -> float:
    r = math.fmod(x, _TWO_PI)
    if r < 0.0:
        r += _TWO_PI
    return 0.0 if r >= _TWO_PI else r


def _wrap_pm(x: float) -> float:
    """An angle difference in [-pi, pi)."""
    return _wrap(x + math.pi) - math.pi


class _Reply(Exception):
    """Raised by a handler for a non-OK return code (values optional)."""

    def __init__(self, rc: int, values=()):
        self.rc, self.values = int(rc), tuple(values)


def _served_model(instrument) -> Tuple[KinematicModel, str, str, Scene, object, str]:
    """(model, edm tool, cam tool, scene, noise, name) of a VirtualRTS, ModelRTS or KinematicModel."""
    from rtsceres import ModelRTS, NoiseModel, VirtualRTS  # the simulators (import late: no cycle)

    if isinstance(instrument, KinematicModel):
        if instrument.dof != 2:
            raise ValueError(f"a total station model has 2 joints (phi, theta); this one has {instrument.dof}")
        if "edm" not in instrument.tools:
            raise ValueError("the model has no tool 'edm'")
        return instrument.copy(), "edm", "cam", Scene(), None, "model"
    if isinstance(instrument, VirtualRTS):
        return (instrument.truth, "edm", "cam", instrument.scene, NoiseModel.coerce(instrument.noise),
                instrument.name)
    if isinstance(instrument, ModelRTS):
        return (instrument.model, instrument.edm_tool, instrument.cam_tool, instrument.scene,
                NoiseModel.coerce(instrument.noise), instrument.name)
    raise ValueError(
        f"serve a rtsceres.VirtualRTS, rtsceres.ModelRTS or rtsceres.KinematicModel, got {type(instrument).__name__}"
    )


class ServedInstrument:
    """The state of one served instrument and its RPC handlers (see the module docstring).

    instrument: VirtualRTS, ModelRTS or KinematicModel; scene: overrides the simulator's scene;
    output_dir: where CAM_TakeImage may write (None: nowhere); motorized / atr: the capabilities
    the instrument reports (False makes it a manual theodolite / a motorised one without ATR).
    ``handle(line)`` executes one request line (bytes without the line end) and returns the reply
    line, or None for a blank line; thread-safe (one request at a time).
    """

    def __init__(self, instrument, *, scene: Optional[Scene] = None, output_dir=None, motorized: bool = True,
                 atr: bool = True):
        model, self._edm, self._cam, own_scene, noise, self.name = _served_model(instrument)
        self._simulator = instrument
        self._model = model
        self.scene = own_scene if scene is None else scene
        if not isinstance(self.scene, Scene):
            raise ValueError(f"scene must be an rtsceres.Scene, got {type(self.scene).__name__}")
        self._noise = noise
        self._rng = np.random.default_rng(noise.seed if noise is not None else 0)
        self.output_dir = None if output_dir is None else os.path.abspath(os.fspath(output_dir))
        self.motorized, self.atr = bool(motorized), bool(atr) and bool(motorized)
        # camera tools per zoom level
        cams = model.cameras
        self._zoom_tools = []
        k = 1
        while f"cam@zoom{k}" in model.tools and f"cam@zoom{k}" in cams and k <= len(_ZOOM_FACTORS):
            self._zoom_tools.append(f"cam@zoom{k}")
            k += 1
        if not self._zoom_tools and self._cam in model.tools and self._cam in cams:
            self._zoom_tools = [self._cam]
        self.lock = threading.Lock()
        self._reset_state()
        self._table = self._build_table()

    # -- state -----------------------------------------------------------------------------------

    def _reset_state(self) -> None:
        self.phi, self.theta = 0.0, 0.5 * math.pi
        self._motion = ServedMotion(self._simulator, self.phi, self.theta)
        self.orientation = 0.0
        self.station = (0.0, 0.0, 0.0)
        self.instrument_height = 0.0
        self.target_height = 0.0
        self.prism_constant = 0.0
        self.ppm = 0.0
        self.atmosphere = (0.658e-6, 1013.25, 12.0, 12.0)  # wavelength m, hPa, degC dry, degC wet
        self.precision = 15
        self.edm_mode = 2
        self.incline_switch = 1
        self.user_atr = False
        self.user_lock = False
        self.target_type = 0
        self.prism_type = 0
        self.tolerance = (1e-5, 1e-5)
        self.timeout = (15.0, 15.0)
        self.laser_pointer = False
        self._distance: Optional[Tuple[float, float, bool]] = None  # (slope distance, height offset, by hand)
        self._tracking = False
        self.zoom_level = 1
        self.camera_distance = DEFAULT_CAMERA_DISTANCE
        self.image_name, self.image_number = "image", 0
        self.requests = 0

    @property
    def has_camera(self) -> bool:
        return bool(self._zoom_tools)

    @property
    def controls(self) -> Tuple[float, float]:
        """(phi, theta): where the motors are."""
        return self.phi, self.theta

    def _move(self, phi: float, theta: float) -> None:
        self._motion.position(_wrap(phi), _wrap(theta))  # takes the motors' time (with dynamics)
        self.phi, self.theta = _wrap(phi), _wrap(theta)
        self._distance = None

    def _sync(self) -> None:
        """Before each request: axes under velocity control or lock moved on with the time."""
        moved = self._motion.sync()
        if moved is not None:
            phi, theta = _wrap(moved[0]), _wrap(moved[1])
            if (phi, theta) != (self.phi, self.theta):
                self.phi, self.theta, self._distance = phi, theta, None

    @property
    def face(self) -> int:
        return 1 if self.theta < math.pi else 2

    # -- noise -----------------------------------------------------------------------------------

    def _pointing(self) -> Tuple[float, float]:
        """The controls with the encoder error: where the readings and measurements are taken."""
        nm = self._noise
        if nm is None or nm.angle == 0.0:
            return self.phi, self.theta
        return self.phi + self._rng.normal(0.0, nm.angle), self.theta + self._rng.normal(0.0, nm.angle)

    def _readings(self, phi: float, theta: float) -> Tuple[float, float]:
        hz, v = _wrap(phi + self.orientation), _wrap(theta)
        nm = self._noise
        if nm is not None and nm.angle_quantum > 0.0:
            q = nm.angle_quantum
            hz, v = _wrap(round(hz / q) * q), _wrap(round(v / q) * q)
        return hz, v

    def _edm_noise(self, d: float) -> float:
        nm = self._noise
        if nm is None:
            return d
        if nm.distance > 0.0 or nm.distance_ppm > 0.0:
            d += (nm.distance + 1e-6 * nm.distance_ppm * abs(d)) * self._rng.standard_normal()
        if nm.outlier_rate > 0.0 and self._rng.random() < nm.outlier_rate:
            d += nm.outlier_size if self._rng.random() < 0.5 else -nm.outlier_size
        if nm.quantum > 0.0:
            d = round(d / nm.quantum) * nm.quantum
        return d

    def _point_noise(self, p: np.ndarray) -> np.ndarray:
        nm = self._noise
        if nm is None:
            return p
        if nm.coordinate > 0.0:
            p = p + self._rng.normal(0.0, nm.coordinate, size=3)
        if nm.outlier_rate > 0.0 and self._rng.random() < nm.outlier_rate:
            u = self._rng.normal(size=3)
            p = p + nm.outlier_size * u / max(float(np.linalg.norm(u)), 1e-300)
        if nm.quantum > 0.0:
            p = np.round(p / nm.quantum) * nm.quantum
        return p

    # -- geometry --------------------------------------------------------------------------------

    def _ray(self, phi: float, theta: float) -> Tuple[np.ndarray, np.ndarray]:
        T = np.asarray(self._model.tool_pose(self._edm, phi, theta))
        return T[:3, 3].copy(), T[:3, 2].copy()

    def _rotation(self) -> np.ndarray:
        """R(o): the model's reference frame -> the station frame (azimuths turned by o)."""
        c, s = math.cos(self.orientation), math.sin(self.orientation)
        return np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])

    def _to_station(self, p: np.ndarray) -> np.ndarray:
        e0, n0, h0 = self.station
        return np.array([e0, n0, h0 + self.instrument_height]) + self._rotation() @ p

    def _hit(self, phi: float, theta: float) -> Optional[float]:
        """The geometric distance |P - O| to the nearest target in the beam, or None."""
        kind = "prism" if self.target_type == 0 else "reflectorless"
        names = self.scene.names
        if not names:
            return None
        P = self.scene.coordinates_at(self._motion.time.now)[np.array([k == kind for k in self.scene.kinds])]
        if P.shape[0] == 0:
            return None
        O, z = self._ray(phi, theta)
        r = P - O
        along = r @ z
        off = np.linalg.norm(r - along[:, None] * z, axis=1)
        ok = (along > 0.0) & (off <= BEAM_RADIUS)
        if not np.any(ok):
            return None
        return float(np.min(np.linalg.norm(r[ok], axis=1)))

    def _corrected(self, d: float) -> float:
        return d * (1.0 + 1e-6 * self.ppm) + self.prism_constant

    def _measure_now(self, phi: float, theta: float) -> Optional[float]:
        self._motion.measurement(self._tracking, self.edm_mode)
        d = self._hit(phi, theta)
        return None if d is None else self._edm_noise(self._corrected(d))

    def _current_distance(self, phi: float, theta: float) -> Optional[Tuple[float, float, bool]]:
        if self._tracking:
            d = self._measure_now(phi, theta)
            return None if d is None else (d, 0.0, False)
        return self._distance

    def _find_prism(self, half_hz: float, half_v: float) -> bool:
        """Aim at the prism nearest the line of sight whose aimed controls lie within the window;
        False (motors unmoved) if there is none."""
        best = None
        face = self.face
        O, z = self._ray(self.phi, self.theta)
        reach = math.hypot(half_hz, half_v) + 0.1
        for name, xyz, kind in zip(self.scene.names, self.scene.coordinates_at(self._motion.time.now), self.scene.kinds):
            if kind != "prism":
                continue
            r = xyz - O
            n = float(np.linalg.norm(r))
            if n == 0.0 or math.acos(max(-1.0, min(1.0, float(r @ z) / n))) > reach:
                continue  # far outside the window: not worth an aim
            try:
                phi, theta, _ = self._model.aim(np.asarray(xyz, dtype=float), tool=self._edm, face=face)
            except ValueError:
                continue
            dh, dv = _wrap_pm(float(phi) - self.phi), float(theta) - self.theta
            if abs(dh) <= half_hz and abs(dv) <= half_v:
                score = math.hypot(dh, dv)
                if best is None or score < best[0]:
                    best = (score, float(phi), float(theta), name)
        if best is None:
            return False
        self._move(best[1], best[2])
        self._found = best[3]
        return True

    def _atr(self) -> None:
        if not self.atr:
            raise _Reply(RC.NA)
        if not self._find_prism(ATR_HALF_FIELD, ATR_HALF_FIELD):
            raise _Reply(RC.AUT_NO_TARGET)

    # -- camera ----------------------------------------------------------------------------------

    def _camera(self, cam: int) -> Tuple[str, CameraIntrinsics]:
        if cam not in (0, 1):
            raise ParamError(f"camera {cam}: 0 (overview) or 1 (telescope)")
        if not self._zoom_tools:
            raise _Reply(RC.NA)
        tool = self._zoom_tools[self.zoom_level - 1]
        return tool, self._model.cameras[tool]

    def _camera_pose(self, cam: int) -> Tuple[np.ndarray, np.ndarray, CameraIntrinsics]:
        """(centre relative to the instrument centre, R, intrinsics) in the station frame."""
        tool, intr = self._camera(cam)
        phi, theta = self._pointing()
        T = np.asarray(self._model.tool_pose(tool, phi, theta))
        Ro = self._rotation()
        return Ro @ T[:3, 3], Ro @ T[:3, :3], intr

    def _crosshair(self) -> Tuple[float, float]:
        tool, intr = self._camera(0)
        phi, theta = self._pointing()
        O, z = self._ray(phi, theta)
        p = O + self.camera_distance * z
        r = self._model.project(phi, theta, p, tool=tool)
        u, v = float(np.asarray(r.u).reshape(-1)[0]), float(np.asarray(r.v).reshape(-1)[0])
        if not (math.isfinite(u) and math.isfinite(v)):
            raise _Reply(RC.NA)
        return u, v

    def _write_image(self, cam: int) -> None:
        tool, intr = self._camera(cam)
        if self.output_dir is None:
            raise _Reply(RC.NA)
        w, h = int(intr.width), int(intr.height)
        if w <= 0 or h <= 0 or w * h > MAX_IMAGE_PIXELS:
            raise _Reply(RC.NA)
        image = np.zeros((h, w), dtype=np.uint8)
        if len(self.scene):
            phi, theta = self._pointing()
            r = self._model.project(phi, theta, self.scene.coordinates_at(self._motion.time.now), tool=tool)
            for u, v, ok in zip(np.atleast_1d(r.u), np.atleast_1d(r.v), np.atleast_1d(r.visible)):
                if ok:
                    iu, iv = int(round(float(u))), int(round(float(v)))
                    image[max(iv - 1, 0):iv + 2, max(iu - 1, 0):iu + 2] = 255
        name = f"{self.image_name}_{self.image_number}.pgm"
        path = os.path.join(self.output_dir, name)  # name is a checked file name, never a path
        try:
            with open(path, "xb") as f:
                f.write(f"P5\n{w} {h}\n255\n".encode("ascii") + image.tobytes())
        except OSError:
            raise _Reply(RC.NA) from None
        self.image_number += 1

    # -- the RPC table ---------------------------------------------------------------------------

    def _build_table(self) -> Dict[int, Tuple[str, str, Callable]]:
        s = self
        mot, atr = self.motorized, self.atr

        def angles_only():
            phi, theta = s._pointing()
            return s._readings(phi, theta)

        def simple_mea(wait, mode):
            phi, theta = s._pointing()
            hz, v = s._readings(phi, theta)
            held = s._current_distance(phi, theta)
            if held is None:
                raise _Reply(RC.TMC_ANGLE_OK, (hz, v, 0.0))
            return hz, v, held[0]

        def coordinate():
            phi, theta = s._pointing()
            held = s._current_distance(phi, theta)
            if held is None:
                raise _Reply(RC.TMC_DIST_ERROR)
            d, offset, _ = held
            O, z = s._ray(phi, theta)
            p = s._point_noise(s._to_station(O + d * z))
            return float(p[0]), float(p[1]), float(p[2] - s.target_height + offset)

        def full_mea(wait, mode):
            phi, theta = s._pointing()
            hz, v = s._readings(phi, theta)
            acc = s._noise.angle if s._noise is not None else 0.0
            held = s._current_distance(phi, theta)
            if held is None:
                raise _Reply(RC.TMC_ANGLE_OK, (hz, v, acc, 0.0, 0.0, 0.0, 0.0, 0))
            return hz, v, acc, 0.0, 0.0, 0.0, held[0], 0

        def angle1(mode):
            phi, theta = s._pointing()
            hz, v = s._readings(phi, theta)
            acc = s._noise.angle if s._noise is not None else 0.0
            return hz, v, acc, 0, 0.0, 0.0, acc, 0, s.face - 1

        def quick_dist():
            phi, theta = s._pointing()
            hz, v = s._readings(phi, theta)
            d = s._measure_now(phi, theta)
            s._distance = None if d is None else (d, 0.0, False)
            if d is None:
                raise _Reply(RC.TMC_ANGLE_OK, (hz, v, 0.0))
            return hz, v, d

        def do_measure(cmd, mode):
            if cmd not in (0, 1, 2, 3, 4, 6, 8, 10, 11):
                raise ParamError(f"TMC_DoMeasure command {cmd}")
            if cmd in (1, 6):
                s._tracking = False
                d = s._measure_now(*s._pointing())
                s._distance = None if d is None else (d, 0.0, False)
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
            s._distance = (d, offset, True)
            return ()

        def set_precision(digits):
            if not 0 <= digits <= 15:
                raise ParamError("double precision is 0 .. 15 digits")
            s.precision = digits
            return ()

        def set_station(e0, n0, h0, hi):
            if max(abs(e0), abs(n0), abs(h0)) > 1e8 or abs(hi) > 1e3:
                raise ParamError("station coordinates beyond 1e8 m or instrument height beyond 1 km")
            s.station, s.instrument_height = (e0, n0, h0), hi
            return ()

        def set_height(ht):
            if abs(ht) > 1e3:
                raise ParamError("target height beyond 1 km")
            s.target_height = ht
            return ()

        def set_orientation(hz):
            s.orientation = _wrap(hz - s.phi)
            s._distance = None
            return ()

        def set_prism(c):
            if abs(c) > 1.0:
                raise ParamError("prism constant beyond 1 m (millimetres passed as metres?)")
            s.prism_constant = c
            return ()

        def set_ppm(ppm):
            if abs(ppm) > 1e4:
                raise ParamError("ppm beyond 10000")
            s.ppm = ppm
            return ()

        def set_atm(lam, p, t, tw):
            if not (0.0 < lam < 1e-5 and 0.0 < p < 2000.0 and -100.0 < t < 100.0 and -100.0 < tw < 100.0):
                raise ParamError("atmosphere out of range (wavelength m, pressure hPa, temperatures degC)")
            s.atmosphere = (lam, p, t, tw)
            return ()

        def choice(name, allowed):
            def setter(value):
                if value not in allowed:
                    raise ParamError(f"{name} {value}")
                setattr(s, name, value)
                return ()
            return setter

        def flag(name):
            def setter(value):
                setattr(s, name, bool(value))
                return ()
            return setter

        def position(hz, v, posmode, atrmode, dummy):
            if posmode not in (0, 1) or atrmode not in (0, 1):
                raise ParamError("position mode and ATR mode are 0 or 1")
            s._move(hz - s.orientation, v)
            if atrmode or s.user_atr:
                s._atr()
            return ()

        def change_face(posmode, atrmode, dummy):
            if posmode not in (0, 1) or atrmode not in (0, 1):
                raise ParamError("position mode and ATR mode are 0 or 1")
            s._move(s.phi + math.pi, _TWO_PI - s.theta)
            if atrmode or s.user_atr:
                s._atr()
            return ()

        def fine_adjust(width, height, dummy):
            s._atr()
            return ()

        def search(width, height, dummy):
            if not (0.0 <= width <= _TWO_PI and 0.0 <= height <= math.pi):
                raise ParamError("search window: width 0 .. 2 pi, height 0 .. pi")
            if not s.atr:
                raise _Reply(RC.NA)
            if not s._find_prism(max(0.5 * width, ATR_HALF_FIELD), max(0.5 * height, ATR_HALF_FIELD)):
                raise _Reply(RC.AUT_NO_TARGET)
            return ()

        def lock_in():
            if not s.user_lock:
                raise _Reply(RC.NA)
            s._atr()
            s._motion.lock_in(s.scene, s._found, s._model, s._edm, s.face, s.phi, s.theta)
            return ()

        motor_errors = {"busy": RC.MOT_BUSY, "unavailable": RC.NA, "not started": RC.MOT_NOT_CONFIG,
                        "not constant speed": RC.MOT_NOT_OCONST, "not busy": RC.MOT_NOT_BUSY}

        def motor(error):
            if error is not None:
                raise _Reply(motor_errors[error])
            return ()

        def start_controller(mode):
            if mode not in CONTROLLER_MODES:
                raise ParamError(f"controller mode {mode}")
            return motor(s._motion.start_controller(mode))

        def set_velocity(hz, v):
            if not (abs(hz) <= MAX_COMMANDED_SPEED and abs(v) <= MAX_COMMANDED_SPEED):
                raise ParamError("velocities within -pi .. pi rad/s")
            error = s._motion.set_velocity(hz, v)
            s._distance = None
            return motor(error)

        def stop_controller(mode):
            if mode not in (0, 1):
                raise ParamError("stop mode 0 (normal) or 1 (cut-off)")
            error = s._motion.stop_controller()
            at_rest = s._motion.time.pointing()  # where the axes braked to
            if at_rest is not None:
                s.phi, s.theta, s._distance = _wrap(at_rest[0]), _wrap(at_rest[1]), None
            return motor(error)

        def set_tolerance(hz, v):
            if not (0.0 < hz <= 0.1 and 0.0 < v <= 0.1):
                raise ParamError("positioning tolerance 0 .. 0.1 rad")
            s.tolerance = (hz, v)
            return ()

        def set_timeout(hz, v):
            if not (0.0 < hz <= 600.0 and 0.0 < v <= 600.0):
                raise ParamError("positioning timeout 0 .. 600 s")
            s.timeout = (hz, v)
            return ()

        def meas_distance_angle(program):
            if program not in range(7):
                raise ParamError(f"measurement program {program}")
            phi, theta = s._pointing()
            hz, v = s._readings(phi, theta)
            if program in (2, 3, 4):
                d = s._measure_now(phi, theta)
                s._distance = None if d is None else (d, 0.0, False)
                if d is None:
                    raise _Reply(RC.TMC_ANGLE_OK, (hz, v, 0.0, program))
                return hz, v, d, program
            return hz, v, 0.0, program

        def search_target(dummy):
            return search(0.2, 0.2, 0)

        def datetime_now():
            t = datetime.datetime.now(datetime.timezone.utc)
            return t.year, Byte(t.month), Byte(t.day), Byte(t.hour), Byte(t.minute), Byte(t.second)

        def set_zoom(cam, zoom):
            s._camera(cam)
            if zoom not in _ZOOM_FACTORS or _ZOOM_FACTORS.index(zoom) >= len(s._zoom_tools):
                raise ParamError(f"zoom {zoom}: this camera has {_ZOOM_FACTORS[:len(s._zoom_tools)]}")
            s.zoom_level = _ZOOM_FACTORS.index(zoom) + 1
            return ()

        def get_zoom(cam):
            s._camera(cam)
            return (_ZOOM_FACTORS[s.zoom_level - 1],)

        def cam_pos(cam):
            c, _, _ = s._camera_pose(cam)
            return tuple(float(x) for x in c)

        def cam_dir(cam, dist):
            if not 0.0 < abs(dist) <= 1e5:
                raise ParamError("viewing distance 0 .. 100 km")
            _, R, _ = s._camera_pose(cam)
            return tuple(float(x) for x in dist * R[:, 2])

        def cam_fov(cam, zoom):
            if zoom not in _ZOOM_FACTORS or _ZOOM_FACTORS.index(zoom) >= len(s._zoom_tools):
                raise ParamError(f"zoom {zoom}")
            s._camera(cam)
            intr = s._model.cameras[s._zoom_tools[_ZOOM_FACTORS.index(zoom)]]
            if intr.width <= 0 or intr.height <= 0:
                raise _Reply(RC.NA)
            return 2.0 * math.atan(intr.width / (2.0 * intr.fu)), 2.0 * math.atan(intr.height / (2.0 * intr.fv))

        def inter_orient(calibrated):
            _, intr = s._camera(0)
            if intr.fu != intr.fv or intr.skew != 0.0:
                raise _Reply(RC.NA)
            return float(intr.cu), float(intr.cv), float(intr.fu) * PIXEL_SIZE, PIXEL_SIZE

        def exter_orient(calibrated):
            c, R, _ = s._camera_pose(0)
            roll, pitch, yaw = (float(x) for x in rotation_to_euler_zyx(R))
            return float(c[0]), float(c[1]), float(c[2]), yaw, pitch, roll

        def chip_size(cam):
            _, intr = s._camera(cam)
            return float(intr.width), float(intr.height)

        def set_image_name(cam, name, number):
            s._camera(cam)
            if _FILE_NAME.fullmatch(name) is None or not 0 <= number <= 999999:
                raise ParamError("an image name is a file name (letters, digits, ._-; at most 64), never a path")
            s.image_name, s.image_number = name, number
            return ()

        def take_image(cam):
            s._write_image(cam)
            return ()

        def camera_ready(cam):
            s._camera(cam)
            return ()

        def camera_properties(cam, resolution, compression, quality):
            s._camera(cam)
            if resolution not in (0, 3, 4, 5) or not 0 <= quality <= 100 or compression not in (0, 1):
                raise ParamError("camera properties: resolution 0, 3, 4 or 5; compression 0/1; quality 0 .. 100")
            return ()

        def set_cam_distance(dist, face1):
            if not 0.0 < dist <= 1e5:
                raise ParamError("distance 0 .. 100 km")
            s.camera_distance = dist
            return ()

        def crosshair_int():
            u, v = s._crosshair()
            return int(round(u)), int(round(v))

        def aim_pixel(cam, x, y):
            tool, intr = s._camera(cam)
            phi, theta = s.phi, s.theta
            p = np.asarray(s._model.backproject(phi, theta, x, y, s.camera_distance, tool=tool)).reshape(3)
            try:
                a = s._model.aim(p, tool=s._edm, face=s.face)
            except ValueError:
                raise _Reply(RC.IVPARAM) from None
            s._move(float(a[0]), float(a[1]))
            return ()

        unit = lambda *a: ()  # noqa: E731  (accepted and without effect in a simulation)
        table = {
            0: ("COM_NullProc", "", lambda: ()),
            107: ("COM_SetDoublePrecision", "i", set_precision),
            108: ("COM_GetDoublePrecision", "", lambda: (s.precision,)),
            110: ("COM_GetSWVersion", "", lambda: (3, 50, 0)),
            5003: ("CSV_GetInstrumentNo", "", lambda: (1,)),
            5004: ("CSV_GetInstrumentName", "", lambda: (f"rtsceres {s.name}"[:MAX_NAME],)),
            5008: ("CSV_GetDateTime", "", datetime_now),
            5011: ("CSV_GetIntTemp", "", lambda: (20,)),
            5034: ("CSV_GetSWVersion", "", lambda: (1, 0, 0)),
            5035: ("CSV_GetDeviceConfig", "", lambda: (_DEVICE_CLASS, s._capabilities())),
            2003: ("TMC_GetAngle1", "i", angle1),
            2107: ("TMC_GetAngle5", "i", lambda mode: angles_only()),
            2108: ("TMC_GetSimpleMea", "ii", simple_mea),
            2167: ("TMC_GetFullMeas", "ii", full_mea),
            2117: ("TMC_QuickDist", "", quick_dist),
            2008: ("TMC_DoMeasure", "ii", do_measure),
            2082: ("TMC_GetCoordinate", "ii", lambda w, m: (lambda c: c + (0,) + c + (0,))(coordinate())),
            2116: ("TMC_GetSimpleCoord", "ii", lambda w, m: coordinate()),
            2026: ("TMC_GetFace", "", lambda: (s.face - 1,)),
            2009: ("TMC_GetStation", "", lambda: s.station + (s.instrument_height,)),
            2010: ("TMC_SetStation", "ffff", set_station),
            2011: ("TMC_GetHeight", "", lambda: (s.target_height,)),
            2012: ("TMC_SetHeight", "f", set_height),
            2113: ("TMC_SetOrientation", "f", set_orientation),
            2019: ("TMC_SetHandDist", "ffi", hand_dist),
            2006: ("TMC_SetInclineSwitch", "i", choice("incline_switch", (0, 1))),
            2007: ("TMC_GetInclineSwitch", "", lambda: (s.incline_switch,)),
            2020: ("TMC_SetEdmMode", "i", choice("edm_mode", range(15))),
            2021: ("TMC_GetEdmMode", "", lambda: (s.edm_mode,)),
            2023: ("TMC_GetPrismCorr", "", lambda: (s.prism_constant,)),
            2024: ("TMC_SetPrismCorr", "f", set_prism),
            2028: ("TMC_SetAtmCorr", "ffff", set_atm),
            2029: ("TMC_GetAtmCorr", "", lambda: s.atmosphere),
            2148: ("TMC_SetAtmPpm", "f", set_ppm),
            2151: ("TMC_GetAtmPpm", "", lambda: (s.ppm,)),
            2022: ("TMC_GetSignal", "", lambda: (80.0 if s._hit(s.phi, s.theta) is not None else 0.0, 0)),
            17017: ("BAP_MeasDistanceAngle", "i", meas_distance_angle),
            17021: ("BAP_SetTargetType", "i", choice("target_type", (0, 1))),
            17022: ("BAP_GetTargetType", "", lambda: (s.target_type,)),
            17008: ("BAP_SetPrismType", "i", choice("prism_type", range(13))),
            17009: ("BAP_GetPrismType", "", lambda: (s.prism_type,)),
            1004: ("EDM_Laserpointer", "b", flag("laser_pointer")),
        }
        if mot:
            table.update({
                9027: ("AUT_MakePositioning", "ffiii", position),
                9028: ("AUT_ChangeFace", "iii", change_face),
                9037: ("AUT_FineAdjust", "ffi", fine_adjust),
                9029: ("AUT_Search", "ffi", search),
                9013: ("AUT_LockIn", "", lock_in),
                9007: ("AUT_SetTol", "ff", set_tolerance),
                9008: ("AUT_ReadTol", "", lambda: s.tolerance),
                9011: ("AUT_SetTimeout", "ff", set_timeout),
                9012: ("AUT_ReadTimeout", "", lambda: s.timeout),
                9081: ("AUT_CAM_PositToPixelCoord", "iff", aim_pixel),
                18005: ("AUS_SetUserAtrState", "b", (lambda on: s._set_user("user_atr", on)) if atr
                        else (lambda on: s._na())),
                18006: ("AUS_GetUserAtrState", "", lambda: (s.user_atr,)),
                18007: ("AUS_SetUserLockState", "b", (lambda on: s._set_user("user_lock", on)) if atr
                        else (lambda on: s._na())),
                18008: ("AUS_GetUserLockState", "", lambda: (s.user_lock,)),
                6021: ("MOT_ReadLockStatus", "", lambda: (s._motion.lock_status(),)),
                6001: ("MOT_StartController", "i", start_controller),
                6002: ("MOT_StopController", "i", stop_controller),
                6004: ("MOT_SetVelocity", "ff", set_velocity),
                17020: ("BAP_SearchTarget", "i", search_target),
            })
        table.update({
            23608: ("CAM_SetZoomFactor", "ii", set_zoom),
            23609: ("CAM_GetZoomFactor", "i", get_zoom),
            23611: ("CAM_GetCamPos", "i", cam_pos),
            23613: ("CAM_GetCamViewingDir", "if", cam_dir),
            23619: ("CAM_GetCameraFoV", "ii", cam_fov),
            23602: ("CAM_OVC_ReadInterOrient", "b", inter_orient),
            23603: ("CAM_OVC_ReadExterOrient", "b", exter_orient),
            23624: ("CAM_OVC_GetActCameraCentre", "", lambda: s._crosshair()),
            23625: ("CAM_OVC_SetActDistance", "fb", set_cam_distance),
            23671: ("CAM_OAC_GetCrossHairPos", "", crosshair_int),
            23668: ("CAM_AF_GetChipWindowSize", "i", chip_size),
            23622: ("CAM_SetActualImageName", "isi", set_image_name),
            23623: ("CAM_TakeImage", "i", take_image),
            23627: ("CAM_IsCameraReady", "i", camera_ready),
            23633: ("CAM_SetCameraProperties", "iiii", camera_properties),
        })
        return table

    def _set_user(self, name: str, on: bool):
        setattr(self, name, bool(on))
        if name == "user_lock" and not on:
            self._motion.release()
        return ()

    def _na(self):
        raise _Reply(RC.NA)

    def _capabilities(self) -> int:
        flags = _CAP_POINTER | _CAP_REFLECTORLESS
        if self.motorized:
            flags |= _CAP_MOTORIZED
        if self.atr:
            flags |= _CAP_ATR
        return flags

    # -- one request -----------------------------------------------------------------------------

    def handle(self, line: bytes) -> Optional[bytes]:
        """The reply to one request line (without CR LF), None for a blank line."""
        line = line.lstrip(b"\n\r").rstrip(b"\r")
        if not line:
            return None
        try:
            request = parse_request(line)
        except WireError as error:
            return format_reply(error.comcode, error.trid, 0)
        entry = self._table.get(request.rpc)
        if entry is None:
            return format_reply(RC.COM_PROC_UNAVAIL, request.trid, 0, crc=request.crc)
        _, signature, handler = entry
        with self.lock:
            self.requests += 1
            try:
                self._sync()
                values = handler(*parse_params(request.params, signature))
                rc = RC.OK
            except ParamError:
                rc, values = RC.IVPARAM, ()
            except _Reply as reply:
                rc, values = reply.rc, reply.values
            except ValueError:  # a model that cannot answer here (e.g. aiming into the critical region)
                rc, values = RC.IVPARAM, ()
            try:
                return format_reply(0, request.trid, rc, values, precision=self.precision, crc=request.crc)
            except ValueError:  # a non-finite value: never send NaN
                return format_reply(0, request.trid, RC.NA, crc=request.crc)


#: Longest instrument name sent.
MAX_NAME = 64
