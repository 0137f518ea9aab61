"""The instrument API shared by the simulators: faces, `Measurement`, `ImagePoints`, the noise
pipeline and the pointing state.

Device API (Sec. 3.1.2): ``measure_edm(phi, theta, d)`` is F_EDM (eq. 11), ``backproject(phi,
theta, u, v, d)`` is F_CAM (eq. 12), ``camera`` the intrinsics; `rtsceres.record` needs only these.

Instrument API (simulator in the loop, Sec. 5 and Fig. 13): like a real instrument's API
(GeoCOM-like) on a `rtsceres.scene.scene.Scene` of named targets, ``turn_to(phi, theta)`` sets the
pointing (``pointing``), ``face`` and ``change_face()`` the face, ``measure(target)`` turns to a
target (a scene name or a point) in the current face and reports Hz, V and the slope distance
(`Measurement`), and ``image_points()`` the pixels of the scene's targets seen by the camera
(`ImagePoints`).

Time (`rtsceres.motion.instrument_time`): every instrument has a clock, ``time`` (s). With axis
``dynamics`` ``turn_to``, ``change_face`` and ``measure`` take the seconds the motors need
(``turn_to`` returns them), ``pointing`` is where the axes are at ``time`` (also while they
move), and ``set_velocity`` / ``stop`` / ``wait`` drive the axes at commanded speeds; with
``timing`` a distance measurement takes its EDM mode's duration and ``image_points`` waits for the
camera's next frame. Measurements and images carry their time stamp. Without either, everything
is instantaneous as on a static simulator (the clock moves only by ``wait`` and tracking).

Faces: face I has V = theta in [0, pi), face II in [pi, 2 pi) (``turn_to`` sets the face from
theta; `face_of`). ``change_face()`` turns to `other_face`: (phi + pi, 2 pi - theta) mod 2 pi
(Hz + 200 gon, V_II = 400 gon - V_I; the paper's phi - pi, -theta is the same modulo 2 pi); on an
imperfect instrument that pointing is near, not on, the previous line of sight. ``measure`` aims
exactly in the current face, so the two faces of one target show the classic two-face signature
of the instrument's errors (`rtsceres.VirtualRTS`, `rtsceres.instrument.surveying_errors`).

Positioning (docs/design.md "What a served instrument reports"): with a ``positioning_tolerance``
tol > 0 a positioning by angles to the controls c (``turn_to``, ``change_face``) stops the motors
at the true pointing p = c + t, t uniform in [-tol, tol] per axis, drawn once per positioning; p
stays while the instrument rests (``pointing`` is p). Every reading (``read_angles``) is p + e, e
the encoder noise drawn fresh per reading, then the display quantum. Aiming at a target
(``measure``) ends on the target, as an ATR measurement does (the ATR measures the prism's
residual offset from the crosshair and the instrument corrects it): its angles are the aimed
controls + e. Tolerance 0 (the default) positions exactly. The device API (``measure_edm``,
``backproject``, ``image_points`` / ``image`` at given angles) keeps its meaning: it evaluates at
the controls it is given, with the per-call pointing noise.

`_InstrumentAPI` applies the noise (`rtsceres.common.noise`) once for every simulator, in this order:
pointing error, distance / pixel error, the simulator's noise-free kinematics, coordinate error,
gross errors, quantisation. A simulator supplies only the noise-free kinematics:

* ``_edm_points(phi, theta, d)`` and ``_camera_points(camera, phi, theta, u, v, d)`` (broadcast
  arrays, shape (..., 3)), with ``_camera_for(zoom)`` naming the camera of a zoom level;
* ``_aim(points (N, 3), face) -> (phi, theta, distance)`` and
  ``_project(phi, theta, points (N, 3)) -> (uv (N, 2), distance (N,), visible (N,))``;
* ``_copy_own_state(other)`` for the arrays a copy must not share.
"""

from __future__ import annotations

import copy
import math
from typing import NamedTuple, Optional, Tuple

import numpy as np

from rtsceres._core import CameraIntrinsics
from rtsceres.common.names import zoom_tool  # noqa: F401 (part of this API)
from rtsceres.common.validation import angles, as_array, broadcast, is_integer, scalar_angle, wrap
from rtsceres.motion.instrument_time import InstrumentTime
from rtsceres.common.noise import NoiseModel
from rtsceres.scene.scene import Scene

__all__ = ["TargetHidden", "Measurement", "AngleReading", "ImagePoints", "other_face", "face_of", "zoom_tool",
           "MAX_POSITIONING_TOLERANCE"]

#: The largest positioning tolerance accepted (rad): beyond 0.1 rad (6 degrees) a value is an
#: angle in another unit, not a servo's residual.
MAX_POSITIONING_TOLERANCE = 0.1


class TargetHidden(ValueError):
    """A target behind a surface of the scene, seen from the instrument: the EDM and the ATR see
    nothing through a surface (`rtsceres.scene.beam`), as on an instrument, whose prism program
    then answers without a distance."""


class Measurement(NamedTuple):
    """What an instrument reports after turning to a target (like GeoCOM's distance-and-angle
    measurement): the controls hz = phi and v = theta (rad, [0, 2 pi), with the encoder error if
    noise is on), the slope distance (m) from the EDM origin along the ray (with the EDM error),
    the face (1 or 2), the target's scene name (None for a bare point) and the time (s, the
    instrument's clock when the angles were read, at the end of the measurement).
    ``measure_edm(hz, v, slope_distance)`` is the target (noise off)."""

    hz: float
    v: float
    slope_distance: float
    face: int
    target: Optional[str] = None
    time: float = 0.0


class AngleReading(NamedTuple):
    """The instrument's angle readings Hz, V (rad, [0, 2 pi), with the encoder error) at its
    clock's time (s): where the axes are, also while they move."""

    hz: float
    v: float
    time: float


class ImagePoints(NamedTuple):
    """The scene's targets visible in the camera: their names, pixels (K, 2) (u, v; with pixel
    noise if on) and ray lengths (K,) from the camera centre, in scene order; the frame's
    exposure time (s)."""

    names: Tuple[str, ...]
    uv: np.ndarray
    distance: np.ndarray
    time: float = 0.0


def other_face(phi, theta):
    """The controls of the same line of sight in the other face: ((phi + pi) mod 2 pi,
    (2 pi - theta) mod 2 pi), Hz + 200 gon and V' = 400 gon - V (Sec. 5 "Faces"; the paper's
    phi - pi, -theta is the same modulo 2 pi). Exact for an ideal instrument; on a real one the
    line of sight differs by twice the collimation and index effects. Numpy broadcasting."""
    p, t = broadcast(phi=angles(phi, "phi"), theta=angles(theta, "theta"))
    return wrap(p + math.pi), wrap(2.0 * math.pi - t)


def face_of(theta):
    """The face of zenith angles theta: 1 for theta in [0, pi) (mod 2 pi), 2 otherwise."""
    t = wrap(angles(theta, "theta"))
    return np.where(t < math.pi, 1, 2)


def _check_tolerance(tolerance) -> float:
    """A positioning tolerance (rad, >= 0, finite, below 0.1 rad: larger is degrees or gon)."""
    if isinstance(tolerance, bool) or not isinstance(tolerance, (int, float, np.integer, np.floating)):
        raise ValueError(f"positioning_tolerance must be an angle in radians >= 0, got {tolerance!r}")
    tol = float(tolerance)
    if not (math.isfinite(tol) and 0.0 <= tol <= MAX_POSITIONING_TOLERANCE):
        raise ValueError(
            f"positioning_tolerance = {tolerance!r}: an angle in radians in 0 .. {MAX_POSITIONING_TOLERANCE} "
            f"(mgon or arc seconds passed as radians? 0.3 mgon is {0.3 * math.pi / 200_000:.3g} rad)"
        )
    return tol


def copy_camera(c: CameraIntrinsics) -> CameraIntrinsics:
    """An independent copy of camera intrinsics."""
    return CameraIntrinsics(
        fu=c.fu, fv=c.fv, cu=c.cu, cv=c.cv, skew=c.skew, width=c.width, height=c.height, distortion=c.distortion
    )


class _InstrumentAPI:
    """The device API with its noise, pointing state, faces, targets of a scene, measure and
    image_points (see the module docstring); subclasses supply the noise-free kinematics."""

    def _init_instrument(self, scene: Optional[Scene], *, dynamics=None, timing=None, clock=None,
                         positioning_tolerance: float = 0.0) -> None:
        self.scene = Scene() if scene is None else scene
        self._tolerance = _check_tolerance(positioning_tolerance)
        self._phi, self._theta, self._face = 0.0, 0.5 * math.pi, 1
        self._time = InstrumentTime(self._phi, self._theta, dynamics=dynamics, timing=timing, clock=clock)

    # -- noise ---------------------------------------------------------------------------------

    @property
    def noise(self):
        """The noise as given (a `GaussianNoise`, a `NoiseModel` or None)."""
        return self._noise

    def _set_noise(self, noise) -> None:
        self._noise_model = NoiseModel.coerce(noise)
        self._noise = self._noise_model if isinstance(noise, str) else noise

    def reset_noise(self, seed: Optional[int] = None) -> None:
        """Restart the noise generator from `seed` (default: the noise's own seed)."""
        if seed is None:
            seed = self._noise_model.seed if self._noise_model is not None else 0
        if not is_integer(seed) or seed < 0:
            raise ValueError(f"seed must be a non-negative integer or None, got {seed!r}")
        self._rng = np.random.default_rng(seed)

    def _pointing_noise(self, phi: np.ndarray, theta: np.ndarray):
        nm = self._noise_model
        if nm is None or nm.angle == 0.0:
            return phi, theta
        shape = np.broadcast_shapes(np.shape(phi), np.shape(theta))
        ephi = self._rng.normal(0.0, nm.angle, size=shape)
        etheta = self._rng.normal(0.0, nm.angle, size=shape)
        return phi + ephi, theta + etheta

    def _distance_noise(self, d: np.ndarray) -> np.ndarray:
        """d + the EDM error (a + b ppm)."""
        nm = self._noise_model
        if nm is None or (nm.distance == 0.0 and nm.distance_ppm == 0.0):
            return d
        if nm.distance_ppm == 0.0:
            return d + self._rng.normal(0.0, nm.distance, size=d.shape)
        std = nm.distance + 1e-6 * nm.distance_ppm * np.abs(d)
        return d + std * self._rng.standard_normal(size=d.shape)

    def _pixel_noise(self, u: np.ndarray, v: np.ndarray):
        nm = self._noise_model
        if nm is None or nm.pixel == 0.0:
            return u, v
        u = u + self._rng.normal(0.0, nm.pixel, size=u.shape)
        v = v + self._rng.normal(0.0, nm.pixel, size=v.shape)
        return u, v

    def _output_noise(self, points: np.ndarray, *, camera: bool = False) -> np.ndarray:
        """Coordinate noise, gross errors and quantisation of returned points (..., 3) of the EDM or
        of the camera (NoiseModel.camera_quantum)."""
        nm = self._noise_model
        if nm is None:
            return points
        if nm.coordinate > 0.0:
            points = points + self._rng.normal(0.0, nm.coordinate, size=points.shape)
        if nm.outlier_rate > 0.0:
            hit = self._rng.random(size=points.shape[:-1]) < nm.outlier_rate
            direction = self._rng.normal(size=points.shape)
            direction /= np.maximum(np.linalg.norm(direction, axis=-1, keepdims=True), 1e-300)
            points = points + np.where(hit[..., None], nm.outlier_size * direction, 0.0)
        quantum = nm.tool_quantum(camera)
        if quantum > 0.0:
            points = np.round(points / quantum) * quantum
        return points

    def _measurement_noise(self, hz: np.ndarray, v: np.ndarray, distance: np.ndarray):
        """The readings `measure` reports: encoder error on the angles, EDM error, gross errors on
        the distance, rounding (angle_quantum, quantum)."""
        hz, v = self._pointing_noise(hz, v)
        distance = self._distance_noise(distance)
        nm = self._noise_model
        if nm is not None:
            if nm.outlier_rate > 0.0:
                hit = self._rng.random(size=distance.shape) < nm.outlier_rate
                sign = np.where(self._rng.random(size=distance.shape) < 0.5, -1.0, 1.0)
                distance = distance + np.where(hit, sign * nm.outlier_size, 0.0)
            if nm.angle_quantum > 0.0:
                hz = np.round(np.asarray(wrap(hz)) / nm.angle_quantum) * nm.angle_quantum
                v = np.round(np.asarray(wrap(v)) / nm.angle_quantum) * nm.angle_quantum
            if nm.quantum > 0.0:
                distance = np.round(distance / nm.quantum) * nm.quantum
        return hz, v, distance

    # -- the device API (Sec. 3.1.2), noise applied here once for every simulator --------------

    def measure_edm(self, phi, theta, d) -> np.ndarray:
        """F_EDM (eq. 11): the point at distance d (m) along the EDM ray, in the reference frame.

        phi, theta, d broadcast like numpy; scalars give shape (3,), arrays (..., 3). With noise,
        the pointing and the distance are perturbed, then the returned point (coordinate noise,
        gross errors, quantisation; see `NoiseModel`).
        """
        phi_a, theta_a, d_a = angles(phi, "phi"), angles(theta, "theta"), as_array(d, "d")
        _, _, d_b = broadcast(phi=phi_a, theta=theta_a, d=d_a)  # validates, gives the full shape
        phi_n, theta_n = self._pointing_noise(phi_a, theta_a)  # one error pair per pointing
        phi_b, theta_b = np.broadcast_to(phi_n, d_b.shape), np.broadcast_to(theta_n, d_b.shape)
        d_b = self._distance_noise(d_b)
        return self._output_noise(self._edm_points(phi_b, theta_b, d_b))

    def backproject(self, phi, theta, u, v, d, zoom: Optional[int] = None) -> np.ndarray:
        """F_CAM (eq. 12, 96): the point at ray length d (m) from the camera centre on the view ray
        of pixel (u, v), in the reference frame, for the camera of zoom level `zoom` (default: the
        current camera).

        All arguments broadcast; scalars give shape (3,), arrays (..., 3). With noise, the
        pointing and the pixel are perturbed, then the returned point.
        """
        camera = self._camera_for(zoom)
        args = {k: as_array(x, k) for k, x in dict(phi=phi, theta=theta, u=u, v=v, d=d).items()}
        angles(args["phi"], "phi"), angles(args["theta"], "theta")
        _, _, u_b, v_b, d_b = broadcast(**args)
        phi_n, theta_n = self._pointing_noise(args["phi"], args["theta"])  # one error pair per pointing
        phi_b, theta_b = np.broadcast_to(phi_n, d_b.shape), np.broadcast_to(theta_n, d_b.shape)
        u_b, v_b = self._pixel_noise(u_b, v_b)
        return self._output_noise(self._camera_points(camera, phi_b, theta_b, u_b, v_b, d_b), camera=True)

    # -- positioning ---------------------------------------------------------------------------

    @property
    def positioning_tolerance(self) -> float:
        """Where the motors stop around a commanded position (rad per axis; 0: exactly there)."""
        return self._tolerance

    def with_positioning_tolerance(self, tolerance: float):
        """A copy of this instrument (as `with_noise` copies: noise state, scene, pointing) whose
        motors stop within `tolerance` (rad per axis, >= 0; 0: exactly) of a commanded position."""
        other = copy.copy(self)
        other._tolerance = _check_tolerance(tolerance)
        return other

    def _stop_at(self, phi: float, theta: float) -> Tuple[float, float]:
        """Where the motors stop for the command (phi, theta): within the positioning tolerance."""
        tol = self._tolerance
        if tol == 0.0:
            return phi, theta
        t = self._rng.uniform(-tol, tol, size=2)
        return float(wrap(phi + t[0])), float(wrap(theta + t[1]))

    # -- scene and pointing state --------------------------------------------------------------

    @property
    def scene(self) -> Scene:
        """The `Scene` of targets (the object itself: targets added to it are measurable)."""
        return self._scene

    @scene.setter
    def scene(self, scene: Scene) -> None:
        if not isinstance(scene, Scene):
            raise ValueError(f"scene must be an rtsceres.scene.scene.Scene, got {type(scene).__name__}")
        self._scene = scene

    @property
    def pointing(self) -> Tuple[float, float]:
        """The current controls (phi, theta) in [0, 2 pi) (noise-free: where the motors are)."""
        moving = self._time.pointing()
        if moving is None:
            return self._phi, self._theta
        return float(wrap(moving[0])), float(wrap(moving[1]))

    # -- time ----------------------------------------------------------------------------------

    @property
    def time(self) -> float:
        """The instrument's clock (s)."""
        return self._time.now

    @property
    def clock(self):
        """The `rtsceres.motion.clock` clock (virtual unless made real-time)."""
        return self._time.clock

    @property
    def dynamics(self):
        """The (Hz, V) `AxisDynamics`, or None (positioning takes no time)."""
        return self._time.dynamics

    @property
    def timing(self):
        """The `MeasurementTiming`, or None (measurements take no time)."""
        return self._time.timing

    @property
    def speeds(self) -> Tuple[float, float]:
        """The axes' speeds now (rad/s)."""
        return self._time.speeds()

    def read_angles(self) -> AngleReading:
        """Read Hz and V now (the encoder error and the output rounding of the noise model)."""
        phi, theta = self.pointing
        hz, v, _ = self._measurement_noise(np.array([phi]), np.array([theta]), np.zeros(1))
        return AngleReading(float(wrap(hz[0])), float(wrap(v[0])), self._time.now)

    def with_time(self, *, dynamics=None, timing=None, clock=None):
        """A copy of this instrument (its noise generator's state, a copy of the scene, its
        pointing) with other axis dynamics, measurement timing and clock (`rtsceres.motion.instrument_time`;
        None: none / a new virtual clock), starting at time 0 at rest."""
        other = copy.copy(self)
        other._time = InstrumentTime(self._phi, self._theta, dynamics=dynamics, timing=timing, clock=clock)
        return other

    def wait(self, seconds) -> float:
        """Let `seconds` of instrument time pass (moving axes move on); returns the new time."""
        return self._time.wait(seconds)

    def set_velocity(self, hz_speed, v_speed) -> None:
        """Velocity control: from now on the axes head for these speeds (rad/s, clamped to the
        axes' limits) at their maximum acceleration; read ``pointing`` as time passes (``wait``).
        Needs axis dynamics."""
        self._time.set_velocity(hz_speed, v_speed)
        self._sync_pointing()

    def stop(self) -> float:
        """Brake the axes to rest; returns the seconds it took (the clock moves on by them)."""
        seconds = self._time.stop()
        self._sync_pointing()
        return seconds

    def _sync_pointing(self) -> None:
        moving = self._time.pointing()
        if moving is not None:
            self._phi, self._theta = float(wrap(moving[0])), float(wrap(moving[1]))
            self._face = 1 if self._theta < math.pi else 2

    def _end_tracking(self, t: float, phi: float, theta: float) -> None:
        """After `rtsceres.track`: the clock at `t`, the axes at rest at (phi, theta)."""
        self._time.place(t, phi, theta)
        self._phi, self._theta = float(wrap(phi)), float(wrap(theta))

    @property
    def face(self) -> int:
        """The current face: 1 (face I) or 2 (face II)."""
        return self._face

    def turn_to(self, phi, theta) -> float:
        """Turn to the controls (phi, theta) (rad); the face follows theta: I for theta in [0, pi)
        (mod 2 pi), II otherwise. Returns the seconds the positioning took (0 without axis
        dynamics); the clock moves on by them."""
        phi = float(wrap(scalar_angle(phi, "phi")))
        theta = float(wrap(scalar_angle(theta, "theta")))
        face = 1 if theta < math.pi else 2
        phi, theta = self._stop_at(phi, theta)
        seconds = self._time.position_to(phi, theta)
        self._phi, self._theta = phi, theta
        self._face = face
        return seconds

    def change_face(self) -> float:
        """Turn to the other face: (phi + pi, 2 pi - theta) mod 2 pi (Hz + 200 gon, V' = 400 gon - V).
        Returns the seconds it took (0 without axis dynamics)."""
        self._sync_pointing()
        phi, theta = self._stop_at(float(wrap(self._phi + math.pi)), float(wrap(2.0 * math.pi - self._theta)))
        seconds = self._time.position_to(phi, theta)
        self._phi, self._theta = phi, theta
        self._face = 2 if self._face == 1 else 1
        return seconds

    def measure(self, target) -> Measurement:
        """Turn to `target` (a scene name or a reference-frame point (3,)) in the current face and
        measure angles and distance. The pointing state becomes the aimed controls. With axis
        dynamics and timing, the turn and the distance measurement take their time; a moving
        target is measured where it was when the measurement began (follow moving targets with
        `rtsceres.track`)."""
        name, xyz = self._scene.resolve(target, self._time.now)
        phi, theta, distance = self._aim(xyz.reshape(1, 3), self._face)
        self._time.position_to(float(phi[0]), float(theta[0]))
        self._phi, self._theta = float(phi[0]), float(theta[0])
        blocked = self._blocked(phi, theta, xyz.reshape(1, 3))
        if blocked[0] is not None:
            what = f"target {name!r}" if name is not None else f"the point {np.round(xyz, 4).tolist()}"
            surface, along = blocked[0]
            raise TargetHidden(f"{what} is hidden from the instrument by the scene's surface {surface!r} "
                               f"({along:.3f} m along the line of sight, the target at {float(distance[0]):.3f} m): "
                               "nothing is measured through a surface; measure it from where it is in view")
        self._time.wait(self._time.edm_duration())
        hz, v, distance = self._measurement_noise(phi, theta, distance)
        return Measurement(float(wrap(hz[0])), float(wrap(v[0])), float(distance[0]), self._face, name,
                           self._time.now)

    def _blocked(self, phi, theta, points):
        """Per point (N,): None when nothing stands between the EDM's origin at (phi, theta) (N,)
        and the point (N, 3), else (the surface's name, its distance along the line of sight)."""
        from rtsceres.scene.beam import ON_SURFACE, first_surface

        points = np.asarray(points, dtype=float).reshape(-1, 3)
        if not self._scene.occluders:
            return [None] * len(points)
        phi, theta = (np.asarray(a, dtype=float).reshape(-1) for a in (phi, theta))
        origin = np.asarray(self._edm_points(phi, theta, np.zeros_like(phi)), dtype=float).reshape(-1, 3)
        ray = points - origin
        length = np.linalg.norm(ray, axis=1)
        along, index, _ = first_surface(self._scene, origin, ray / np.where(length > 0.0, length, 1.0)[:, None])
        return [None if a >= n - ON_SURFACE else (self._scene.occluders[int(k)].name, float(a))
                for a, n, k in zip(along, length, index)]

    def _hidden(self, phi, theta, points) -> np.ndarray:
        """(N,) bool: a surface stands between the instrument and each point (`_blocked`)."""
        return np.array([b is not None for b in self._blocked(phi, theta, points)], dtype=bool)

    def image_points(self, phi=None, theta=None) -> ImagePoints:
        """Pixels of the scene's targets visible in the camera at (phi, theta) (default: the current
        pointing): in front of the camera and inside the image [-0.5, W - 0.5] x [-0.5, H - 0.5].
        With noise, the pointing (one error pair) and the pixels are perturbed. With timing, the
        image is the camera's next frame (the clock moves on to its exposure time, its stamp)."""
        if (phi is None) != (theta is None):
            raise ValueError("pass both phi and theta, or neither for the current pointing")
        exposure = self._time.next_frame()
        if phi is None:
            phi, theta = self.pointing
        phi, theta = scalar_angle(phi, "phi"), scalar_angle(theta, "theta")
        names, points = self._scene.names, self._scene.coordinates_at(exposure)
        if not names:
            return ImagePoints((), np.zeros((0, 2)), np.zeros(0), exposure)
        phi_n, theta_n = self._pointing_noise(np.float64(phi), np.float64(theta))
        uv, distance, visible = self._project(float(phi_n), float(theta_n), points)
        uv, distance = uv[visible], distance[visible]
        nm = self._noise_model
        if nm is not None and nm.pixel > 0.0:
            uv = uv + self._rng.normal(0.0, nm.pixel, size=uv.shape)
        return ImagePoints(tuple(n for n, ok in zip(names, visible) if ok), uv, distance, exposure)

    def image(self, phi=None, theta=None, *, samples: int = 4, exposure: float = 1.0, background=0.0,
              sensor_noise=None, lighting=None, color: bool = False):
        """The camera's picture of the scene's surfaces at (phi, theta) (default: the current
        pointing), rendered through the instrument's own kinematics (`rtsceres.render`, the
        current zoom level's camera): a `RenderResult`. With noise the pointing is perturbed (one
        error pair, as `image_points`); `sensor_noise` (`SensorNoise`) adds shot and read noise;
        `lighting` (`Lighting`) and `color` as for `render`. With timing, the image is the
        camera's next frame; moving prisms are where they are at the frame's time."""
        from rtsceres.scene.rendering import render

        if (phi is None) != (theta is None):
            raise ValueError("pass both phi and theta, or neither for the current pointing")
        frame = self._time.next_frame()
        if phi is None:
            phi, theta = self.pointing
        phi, theta = scalar_angle(phi, "phi"), scalar_angle(theta, "theta")
        phi_n, theta_n = self._pointing_noise(np.float64(phi), np.float64(theta))
        model, tool = self._rendering_camera()
        # the scene as it is at the frame's time: moving prisms where they are then
        return render(model, float(phi_n), float(theta_n), self._scene.snapshot(frame), tool=tool, samples=samples,
                      exposure=exposure, background=background, noise=sensor_noise, lighting=lighting,
                      color=color)

    # -- copies --------------------------------------------------------------------------------

    def with_noise(self, noise):
        """A copy of this instrument with `noise` (`GaussianNoise`, `NoiseModel`, "survey" or None:
        noise-free), its generator freshly seeded, with a copy of the scene and the same pointing
        state (and zoom level)."""
        other = copy.copy(self)
        other._set_noise(noise)
        other.reset_noise()
        return other

    def __copy__(self):
        # an independent instrument: own arrays, a copy of the scene, and a copy of the noise
        # generator's state (both continue with the same sequence but do not disturb each other)
        other = type(self).__new__(type(self))
        other.__dict__.update(self.__dict__)
        other._rng = copy.deepcopy(self._rng)
        other._scene = self._scene.copy()
        other._time = self._time.copy()
        self._copy_own_state(other)
        return other

    def __deepcopy__(self, memo):
        return self.__copy__()
