"""The instrument a GeoCOM server serves: its state, and the dispatch of requests to its RPC handlers.

`ServedInstrument` wraps any simulator of the package: a `rtsceres.VirtualRTS` (served through
its exact model ``truth``), a `rtsceres.ModelRTS` (its ``model``) or a bare
`rtsceres.KinematicModel`, with the simulator's `Scene` of targets and its `NoiseModel`. One
state, one lock: requests from all clients are executed one at a time, as on a real instrument.
Positioning answers at once unless the simulator has axis dynamics; then it takes the motors'
time, paced by the wall clock with a real-time clock (`rtsceres.geocom.motion`: velocity control,
lock on moving prisms).

The procedures, by GeoCOM subsystem, each with its conventions in its module's docstring:

* `rtsceres.geocom.rpc_identity`: COM and CSV (handshake, reply precision, identity);
* `rtsceres.geocom.rpc_measurement`: TMC, BAP measurement and EDM (angles, distances, coordinates,
  station, corrections);
* `rtsceres.geocom.rpc_positioning`: AUT, AUS and MOT (positioning, ATR, lock, motors);
* `rtsceres.geocom.rpc_search`: the search programs (PowerSearch, search window, user spiral,
  fine-adjust mode);
* `rtsceres.geocom.rpc_camera`: CAM (zoom, interior and exterior orientation, crosshair, images);
* `rtsceres.geocom.rpc_file_transfer`: FTR (list, download and delete the images, kept by
  `rtsceres.geocom.image_store`).

The EDM, the ATR (`rtsceres.geocom.atr`), the lock and the camera see one scene at one time: the
beam stops at the first thing it meets (`rtsceres.scene.beam`), nothing is found or measured
through a surface, and images show the scene as it is at the frame's time.

Those modules are parts of `ServedInstrument`: each builds its subsystem's handlers on one
instrument and reads and sets its state (private attributes included); this module keeps the
state, the readings, the noise, the EDM ray and the station frame they share.

Pointing, readings and points (docs/design.md "What a served instrument reports")
----------------------------------------------------------------------------------
``phi``, ``theta`` are where the motors truly are: the true pointing p. A positioning by angles
to the controls c (``AUT_MakePositioning``, ``AUT_ChangeFace``, ``AUT_CAM_PositToPixelCoord``)
stops the motors at p = c + t, t uniform in [-tol, tol] per axis, drawn once per positioning
(tol the simulator's ``positioning_tolerance``: 0, exact, for noise-free instruments, 0.3 mgon for
the presets with noise); p stays while the instrument rests. ATR (positioning with ATR,
``AUT_FineAdjust``, search, lock) ends on the prism, as a real ATR corrects its residual offset.
Velocity control and the lock move p continuously.

Every angle reading (``TMC_GetAngle*``, the angles of ``TMC_GetSimpleMea``, ``TMC_GetFullMeas``,
``TMC_QuickDist``, ``BAP_MeasDistanceAngle``) is r = p + e, e ~ N(0, NoiseModel.angle) per axis,
fresh per reading, then the orientation and the display quantum: the instrument reads
Hz = phi + o (mod 2 pi), o the orientation offset (``TMC_SetOrientation(Hz)`` makes the current
reading Hz), and V = theta: face I for V in [0, pi), face II for [pi, 2 pi) (the package's
conventions: ``change_face`` is (phi + pi, 2 pi - theta)). A client that rounds its angles
(geocompy sends 6 decimals) lands on the rounded angles (and within the tolerance of them).

Measured distances are taken along the EDM beam at p (with the EDM noise; in lock mode along
the ATR-corrected direction, whose angles the readings then report, `rpc_measurement`); coordinates
(``TMC_GetCoordinate``) are the point on that beam at p at the hand or measured distance (with
the coordinate noise and quantum); the camera's exterior orientation, crosshair and images are
those at p. So the instrument's points are at its actual pointing while the angles it reports
carry the reading noise: a recorder that takes the readings after a positioning as the controls
(`rtsceres.geocom.recorder`) records the errors-in-variables case, controls = readings, points at
the actual pointing. The station frame is the model's reference frame turned by o and shifted to
the station (``TMC_SetStation``).

Noise
-----
From the simulator's `NoiseModel` (its seed): readings get the encoder error, distances the EDM
error (a + b ppm) and gross errors, points the coordinate error, then the quantisation.
Noise-free simulators with tolerance 0 answer exactly.

Parameters of the wrong count or type, or out of range: RC IVPARAM. Unknown procedures: RC_COM
COM_PROC_UNAVAIL. Without motors (``motorized=False``) the AUT, AUS and MOT procedures and the
search programs are unavailable; without ATR (``atr=False``) ATR requests answer NA; without camera intrinsics the
CAM procedures answer NA.
"""

from __future__ import annotations

import logging
import math
import os
import threading
from typing import Callable, Dict, Optional, Tuple

import numpy as np

from rtsceres._core import KinematicModel
from rtsceres.common.noise import NoiseModel
from rtsceres.geocom import (parameters, rpc_camera, rpc_file_transfer, rpc_identity, rpc_measurement,
                             rpc_positioning, rpc_search, rpc_startup)
from rtsceres.geocom.angles import wrap
from rtsceres.geocom.codes import Reply
from rtsceres.geocom.codes import ReturnCode as RC
from rtsceres.geocom.image_store import ImageStore
from rtsceres.geocom.reasons import reason_of
from rtsceres.geocom.motion import ServedMotion
from rtsceres.geocom.rpc_camera import DEFAULT_CAMERA_DISTANCE, MAX_IMAGE_PIXELS, PIXEL_SIZE  # noqa: F401 (public here)
from rtsceres.geocom.rpc_identity import MAX_NAME  # noqa: F401 (public here)
from rtsceres.geocom.rpc_measurement import BEAM_RADIUS
from rtsceres.geocom.rpc_positioning import ATR_HALF_FIELD
from rtsceres.geocom.deferred import Deferred, PendingReply
from rtsceres.geocom.wire import ParamError, WireError, format_reply, parse_params, parse_request
from rtsceres.instrument.model_rts import ModelRTS
from rtsceres.instrument.virtual_rts import VirtualRTS
from rtsceres.scene.scene import Scene

__all__ = ["ServedInstrument", "BEAM_RADIUS", "ATR_HALF_FIELD", "PIXEL_SIZE", "PARSE_CACHE"]

#: Request lines whose parse (header, procedure, parameter values) is kept: a client polls with the
#: same lines over and over, and a hit skips the parsing. Bounded: the cache starts over when full.
PARSE_CACHE = 1024

_logger = logging.getLogger("rtsceres.geocom")

#: The subsystems' handler tables, {RPC number: (name, parameter signature, handler[, defaults])} of
#: an instrument; a later table's entry replaces an earlier one's (start-up first: a subsystem that
#: serves one of its procedures itself wins).
_SUBSYSTEMS = (rpc_startup.rpcs, rpc_identity.rpcs, rpc_measurement.rpcs, rpc_positioning.rpcs, rpc_search.rpcs,
               rpc_camera.rpcs, rpc_file_transfer.rpcs)


def _served_model(instrument) -> Tuple[KinematicModel, str, str, Scene, object, str]:
    """(model, edm tool, cam tool, scene, noise, name) of a VirtualRTS, ModelRTS or KinematicModel."""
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
    """The state of one served instrument and the dispatch to its RPC handlers (module docstring).

    instrument: VirtualRTS, ModelRTS or KinematicModel; scene: overrides the simulator's scene;
    output_dir: where CAM_TakeImage writes its images (None: it keeps them in memory,
    `rtsceres.geocom.image_store`; FTR lists and downloads them either way); motorized / atr: the
    capabilities the instrument reports (False makes it a manual theodolite / a motorised one
    without ATR); image_samples: rays per pixel of CAM_TakeImage (``image_samples`` may be changed
    later, and CAM_SetCameraProperties' quality sets it, `rtsceres.geocom.rpc_camera`); log: a
    callable that receives one line per request (its reply code and, for an error, the reason).
    ``handle(line)`` executes one request line (bytes without the line end) and returns the reply
    line, or None for a blank line; thread-safe (one request at a time).
    """

    def __init__(self, instrument, *, scene: Optional[Scene] = None, output_dir=None, motorized: bool = True,
                 atr: bool = True, image_samples: int = rpc_camera.TAKE_IMAGE_SAMPLES,
                 log: Optional[Callable[[str], None]] = None):
        model, self._edm, self._cam, own_scene, noise, self.name = _served_model(instrument)
        self._simulator = instrument
        self._model = model
        self.scene = own_scene if scene is None else scene
        if not isinstance(self.scene, Scene):
            raise ValueError(f"scene must be an rtsceres.Scene, got {type(self.scene).__name__}")
        self._noise = noise
        self._rng = np.random.default_rng(noise.seed if noise is not None else 0)
        self.positioning_tolerance = float(getattr(instrument, "positioning_tolerance", 0.0))
        self.output_dir = None if output_dir is None else os.path.abspath(os.fspath(output_dir))
        self.images = ImageStore(self.output_dir)
        self.image_samples = rpc_camera.check_samples(image_samples)
        self.log = log
        self.motorized, self.atr = bool(motorized), bool(atr) and bool(motorized)
        self._zoom_tools = rpc_camera.zoom_tools(model, self._cam)  # camera tools per zoom level
        self.lock = threading.Lock()
        self._parsed: Dict[bytes, tuple] = {}   # request line -> its parse (`_prepare`)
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
        self.atmosphere = (rpc_measurement.CARRIER_WAVELENGTH, 1013.25, 12.0, 12.0)  # wavelength m, hPa, degC dry, wet
        self.precision = 15
        self.edm_mode = 2
        self.incline_switch = 1
        self.user_atr = False
        self.user_lock = False
        self.target_type = 0
        self.measurement_program = 0   # BAP_USER_MEASPRG: single, reflector, standard
        self._miss = ""  # why the last measurement found no distance (logged with the reply)
        self.prism_type = 0
        self.tolerance = (1e-5, 1e-5)
        self.timeout = (15.0, 15.0)
        self.laser_pointer = False
        # (slope distance, height offset, by hand, time stamp ms)
        self._distance: Optional[Tuple[float, float, bool, int]] = None
        self._tracking = False
        self._found: Optional[str] = None  # the scene target the last ATR aimed at
        self.zoom_level = 1
        self.camera_distance = DEFAULT_CAMERA_DISTANCE
        self.image_name, self.image_number = "image", 0
        self.requests = 0

    @property
    def has_camera(self) -> bool:
        return bool(self._zoom_tools)

    @property
    def controls(self) -> Tuple[float, float]:
        """(phi, theta): where the motors truly are (the true pointing, noise-free)."""
        return self.phi, self.theta

    def _move(self, phi: float, theta: float, *, exact: bool = False) -> None:
        """A positioning to the controls (phi, theta): the motors stop within the positioning
        tolerance of them (exactly: ATR, which ends on its prism)."""
        tol = self.positioning_tolerance
        if tol > 0.0 and not exact:
            t = self._rng.uniform(-tol, tol, size=2)
            phi, theta = phi + float(t[0]), theta + float(t[1])
        self._motion.position(wrap(phi), wrap(theta))  # takes the motors' time (with dynamics)
        self.phi, self.theta = wrap(phi), wrap(theta)
        self._distance = None

    def _sync(self) -> None:
        """Before each request: axes under velocity control or lock moved on with the time."""
        moved = self._motion.sync()
        if moved is not None:
            phi, theta = wrap(moved[0]), wrap(moved[1])
            if (phi, theta) != (self.phi, self.theta):
                self.phi, self.theta, self._distance = phi, theta, None

    @property
    def face(self) -> int:
        return 1 if self.theta < math.pi else 2

    # -- noise -----------------------------------------------------------------------------------

    @property
    def reflectorless(self) -> bool:
        """Whether the EDM measures without reflector (target type 1)."""
        return self.target_type == 1

    def stamp(self) -> int:
        """The instrument's clock now as a GeoCOM time stamp: integer milliseconds of the
        simulator's time (scene time; 0 where its clock started)."""
        return int(round(self._motion.time.now * 1000.0))

    def _read(self, phi: Optional[float] = None, theta: Optional[float] = None) -> Tuple[float, float]:
        """One angle reading (Hz, V): the true pointing (or the controls (phi, theta) of the lock's
        ATR-corrected direction) + a fresh encoder error, oriented, rounded to the display quantum."""
        if phi is None:
            phi, theta = self.phi, self.theta
        nm = self._noise
        if nm is not None and nm.angle > 0.0:
            phi, theta = phi + self._rng.normal(0.0, nm.angle), theta + self._rng.normal(0.0, nm.angle)
        hz, v = wrap(phi + self.orientation), wrap(theta)
        if nm is not None and nm.angle_quantum > 0.0:
            q = nm.angle_quantum
            hz, v = wrap(round(hz / q) * q), wrap(round(v / q) * q)
        return hz, v

    def _edm_noise(self, d: float, factor: float = 1.0) -> float:
        """The EDM's noise on distance d; `factor` scales its a + b ppm (reflectorless mode)."""
        nm = self._noise
        if nm is None:
            return d
        if nm.distance > 0.0 or nm.distance_ppm > 0.0:
            d += factor * (nm.distance + 1e-6 * nm.distance_ppm * abs(d)) * self._rng.standard_normal()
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

    # -- handlers --------------------------------------------------------------------------------

    def _build_table(self) -> Dict[int, Tuple[str, str, Callable]]:
        table: Dict[int, Tuple[str, str, Callable]] = {}
        for rpcs in _SUBSYSTEMS:
            table.update(rpcs(self))
        return table

    def setter(self, name: str, valid: Callable[..., bool], problem: str) -> Callable:
        """A handler that sets attribute `name` to its parameter (or the tuple of its parameters)
        if ``valid(*parameters)``; else IVPARAM (`problem` says why)."""
        def handler(*values):
            if not valid(*values):
                raise ParamError(problem)
            setattr(self, name, values[0] if len(values) == 1 else values)
            return ()
        return handler

    def choice(self, name: str, allowed) -> Callable:
        """A handler that sets attribute `name` to its one parameter if that is in `allowed`."""
        return self.setter(name, lambda value: value in allowed, f"{name}: one of {list(allowed)}")

    # -- one request -----------------------------------------------------------------------------

    def handle(self, line: bytes) -> Optional[bytes]:
        """The reply to one request line (without CR LF), None for a blank line. A procedure's
        deferred work (`rtsceres.geocom.deferred`) runs in this thread, outside the state's lock."""
        reply = self.begin(line)
        return reply.run() if isinstance(reply, PendingReply) else reply

    def begin(self, line: bytes):
        """`handle` for a server that runs long work elsewhere: the reply line, None for a blank
        line, or a `PendingReply` whose ``run()`` (in any thread) does a procedure's deferred work
        outside the state's lock and returns the reply line. Never raises for a request: a
        procedure that fails unexpectedly answers GRC_UNDEFINED (and is logged)."""
        line = line.lstrip(b"\n\r").rstrip(b"\r")
        if not line:
            return None
        prepared = self._parsed.get(line)
        if prepared is None:
            prepared = self._prepare(line)
            if isinstance(prepared, bytes):
                return prepared   # not a request, or no such procedure: answered at once
        request, name, handler, values = prepared
        with self.lock:
            self.requests += 1
            reason = ""
            try:
                self._sync()
                if isinstance(values, ParamError):
                    raise ParamError(str(values))   # a fresh one: a cached one would grow its traceback
                values = handler(*values)
                if isinstance(values, Deferred):
                    return PendingReply(self, request, name, values)
                rc = 0
            except ParamError as error:
                rc, values, reason = RC.IVPARAM, (), f"bad parameter: {error}"
            except Reply as reply:
                rc, values, reason = reply.rc, reply.values, reason_of(reply)
            except ValueError as error:  # a model that cannot answer here (e.g. aiming into the critical region)
                rc, values, reason = RC.IVPARAM, (), str(error)
            except Exception as error:  # a fault of the procedure: the client gets a code, the server goes on
                _logger.exception("%s (RPC %d) failed on %r", name, request.rpc, line[:80])
                rc, values, reason = RC.UNDEFINED, (), f"the procedure failed ({type(error).__name__})"
            out = self.reply(request, rc, values)
            if self.log is not None:
                self._log(request.rpc, name, rc, reason)
            return out

    def _prepare(self, line: bytes):
        """(request, name, handler, parameter values or their ParamError) of a request line, kept
        in the parse cache (`PARSE_CACHE` lines: clients repeat their polls), or the error reply
        (bytes) of a line that is not a request or names no procedure of this instrument."""
        try:
            request = parse_request(line)
        except WireError as error:
            if self.log is not None:
                self._log(-1, "(not a request)", error.comcode, str(error))
            return format_reply(error.comcode, error.trid, 0)
        entry = self._table.get(request.rpc)
        if entry is None:
            if self.log is not None:
                self._log(request.rpc, "(unknown)", RC.COM_PROC_UNAVAIL, "this instrument has no such procedure")
            return format_reply(RC.COM_PROC_UNAVAIL, request.trid, 0, crc=request.crc)
        name, signature, handler = entry[:3]
        try:
            values = tuple(parameters.check(request.rpc, parse_params(
                request.params, signature, parameters.defaults_of(request.rpc, entry))))
        except ParamError as error:
            values = error   # answered IVPARAM, in order, under the lock
        if len(self._parsed) >= PARSE_CACHE:
            self._parsed.clear()
        prepared = (request, name, handler, values)
        self._parsed[line] = prepared
        return prepared

    def _log(self, rpc: int, name: str, rc: int, reason: str) -> None:
        """One line per request: the procedure, its reply code, and why for an error."""
        try:
            label = RC(rc).name
        except ValueError:
            label = rpc_file_transfer.FtrCode(rc).name if rc in rpc_file_transfer.FtrCode._value2member_map_ else ""
        line = f"{rpc} {name} -> {rc}" + (f" {label}" if label else "")
        if rc != RC.OK:
            line += f": {reason or 'no reason given'}"
        try:
            self.log(line)
        except Exception:  # noqa: BLE001 - a broken log must not break the instrument
            pass

    def reply(self, request, rc: int, values=()) -> bytes:
        """The reply line to `request` with return code `rc` and `values`; a value that cannot be
        sent (not finite, not a GeoCOM type) makes it NA: never NaN, never a half line."""
        try:
            return format_reply(0, request.trid, rc, values, precision=self.precision, crc=request.crc)
        except (ValueError, TypeError):
            return format_reply(0, request.trid, RC.NA, crc=request.crc)
