"""A virtual robotic total station: instrument truth, optional noise, the device API of Sec. 3.1.2.

`VirtualRTS` simulates the two API functions the paper's workflow needs,

    F_EDM(phi, theta, d)        (eq. 11)  ->  ``measure_edm(phi, theta, d)``
    F_CAM(phi, theta, u, v, d)  (eq. 12)  ->  ``backproject(phi, theta, u, v, d)``

from a *physical* description of the instrument (axes as lines in space, tool poses), not from
DH parameters. `VirtualRTS.truth` then derives, in closed form and independently of the
measurement code, the exact `rtsceres.KinematicModel` (DH joints + base + tools, eq. 9-10) that
reproduces the driver: the reference solution every extraction and refinement is tested against.

Conventions (README, DESIGN.md)
-------------------------------
Reference frame x East, y North, z Up; metres and radians; pixels in images.
``phi`` = Hz, clockwise from North seen from above; ``theta`` = V, zenith angle (0 at the zenith).
The ideal instrument is M(phi, theta) = Rz(-phi) Rx(-theta) (eq. 91): the EDM ray points to
(sin phi sin theta, cos phi sin theta, cos theta). Tool frames: z is the EDM ray / camera principal
ray; camera x, y follow image u, v; pinhole K = [[fu, s, cu], [0, fv, cv], [0, 0, 1]], pixel
centres at integer coordinates.

Physical model
--------------
* Standing (vertical) axis: the line through ``vertical_axis_point`` with unit direction
  ``vertical_axis`` (about +z). For the control phi the alidade is turned by the angle -phi about
  it (right-handed), i.e. clockwise seen from above: A(phi) = T(p_v) R(a, -phi) T(-p_v).
* Tilting (trunnion) axis: at phi = 0 the line through ``tilting_axis_point`` with unit direction
  ``tilting_axis`` (about +x). It is carried by the alidade. For the control theta the telescope
  turns by -theta about it: B(theta) = T(p_t) R(t, -theta) T(-p_t).
* Tools: ``edm_pose0`` and ``cam_pose0`` are the 4x4 rigid tool poses at phi = theta = 0 (identity
  for the ideal instrument: pointing at the zenith, camera x East, y North).

  pose(phi, theta) = A(phi) @ B(theta) @ pose0

  (B is applied in the phi = 0 configuration and A carries everything, so the trunnion axis moves
  with the alidade, as on a real instrument.) R(k, angle) is Rodrigues' rotation about the unit
  vector k.

Instrument API (simulator in the loop, Sec. 5 and Fig. 13)
----------------------------------------------------------
Besides F_EDM / F_CAM the driver behaves like a real instrument's API (GeoCOM-like) on a
`rtsceres.scene.Scene` of named targets (``scene=`` of the constructors): ``turn_to(phi, theta)``
sets the pointing (``pointing``), ``face`` and ``change_face()`` the face, ``measure(target)``
turns to a target (a scene name or a point) in the current face and reports Hz, V and the slope
distance (`Measurement`), and ``image_points()`` the pixels of the scene's targets seen by the
camera (`ImagePoints`). `VirtualRTS` aims with its own physical kinematics (Newton on
A(phi) B(theta) pose0, independent of the C++ model); `ModelRTS` offers the same API on any
`KinematicModel` (truth, extracted, optimised, simplified) and aims with ``KinematicModel.aim``.

Faces: face I has V = theta in [0, pi), face II in [pi, 2 pi) (``turn_to`` sets the face from
theta). ``change_face()`` turns to (phi + pi, 2 pi - theta) mod 2 pi (Hz + 200 gon,
V_II = 400 gon - V_I; the paper's phi - pi, -theta is the same modulo 2 pi); on an imperfect
instrument that pointing is near, not on, the previous line of sight. ``measure`` aims exactly in
the current face, so the two faces of one target show the classic two-face signature of the
instrument's errors: with a collimation error c (the EDM ray tilted by c from the perpendicular to
the tilting axis towards its -t end: z_EDM . t = -sin c, t = ``tilting_axis``) and a tilting-axis
error i (t raised by i out of the plane perpendicular to the standing axis a: asin(t . a) = i,
``nonperpendicularity``), (hz_I - (hz_II - pi)) / 2 = c / sin V + i cot V to first order.

Noise (`GaussianNoise`) perturbs, inside each call, the pointing (phi, theta) by the encoder error,
the EDM distance and the pixel; `truth` is always noise-free. ``measure`` aims exactly and reports
the controls with the encoder error and the distance with the EDM error.
"""

from __future__ import annotations

import copy
import dataclasses
import math
from typing import Dict, NamedTuple, Optional, Tuple

import numpy as np

from rtsceres._core import CameraIntrinsics, DHJoint, KinematicModel
from rtsceres.scene import Scene

__all__ = ["GaussianNoise", "VirtualRTS", "ModelRTS", "Measurement", "ImagePoints", "PRESETS"]

#: Names accepted by `VirtualRTS.preset`.
PRESETS = ("ideal", "plt300")

# Tolerance for user-supplied rigid transforms: the same value as rtsceres.RIGID_TOLERANCE
# (orthonormality of R, last row [0 0 0 1]).
_RIGID_TOLERANCE = 1e-9
# Below this sine of the angle between the two axes the DH frame x_2 = z_1 x z_2 is undefined;
# a real RTS has its axes about 90 degrees apart.
_MIN_AXIS_SINE = 1e-6
# Physical aiming (VirtualRTS.measure): the same Newton tolerances as the C++ aim
# (rtsceres/aiming.hpp): stop after a step below 1e-9 rad (the error left is its square), accept a
# residual (tangent of the pointing error) up to 1e-12 rad = 1e-9 m at 1 km; round-off floor
# 64 eps (1 + |coordinates| / distance); at most 0.5 rad per step; 30 halvings.
_AIM_STEP_TOLERANCE = 1e-9
_AIM_RESIDUAL_TOLERANCE = 1e-12
_AIM_FLOOR_ULPS = 64.0
_AIM_MAX_ITERATIONS = 40
_AIM_MAX_STEP = 0.5
_AIM_MAX_HALVINGS = 30
# Targets closer than this (m) to the sphere swept by the tool origins are rejected.
_AIM_MIN_RANGE = 1e-6


# ---------------------------------------------------------------------------------------------
# small numpy helpers
# ---------------------------------------------------------------------------------------------


def _vector(value, name: str) -> np.ndarray:
    try:
        v = np.array(value, dtype=float).reshape(-1)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be a 3-vector of numbers, got {value!r}") from exc
    if v.shape != (3,):
        raise ValueError(f"{name} must be a 3-vector, got {v.size} values")
    if not np.all(np.isfinite(v)):
        raise ValueError(f"{name} contains NaN or Inf: {v.tolist()}")
    return v


def _unit(value, name: str) -> np.ndarray:
    v = _vector(value, name)
    n = float(np.linalg.norm(v))
    if n < 1e-12:
        raise ValueError(f"{name} must be a non-zero direction, got {v.tolist()}")
    return v / n


def _rigid(value, name: str) -> np.ndarray:
    if value is None:
        return np.eye(4)
    try:
        T = np.array(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be a 4x4 rigid transform of numbers") from exc
    if T.shape != (4, 4):
        raise ValueError(f"{name} must be a 4x4 rigid transform, got shape {T.shape}")
    if not np.all(np.isfinite(T)):
        raise ValueError(f"{name} contains NaN or Inf")
    R = T[:3, :3]
    if (
        np.max(np.abs(R.T @ R - np.eye(3))) > _RIGID_TOLERANCE
        or abs(np.linalg.det(R) - 1.0) > _RIGID_TOLERANCE
        or np.max(np.abs(T[3] - [0.0, 0.0, 0.0, 1.0])) > _RIGID_TOLERANCE
    ):
        raise ValueError(
            f"{name} must be rigid: [R t; 0 0 0 1] with R orthonormal and det R = +1 "
            f"(tolerance {_RIGID_TOLERANCE})"
        )
    return T


def _skew(k: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])


def _rotation_about_line(axis: np.ndarray, point: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """T(p) R(axis, angle) T(-p) for an array of angles: shape angle.shape + (4, 4).

    R(k, a) = I + sin(a) [k]_x + (1 - cos(a)) [k]_x^2 (Rodrigues), k a unit vector; the
    translation part is p - R p, so points on the line stay fixed.
    """
    K = _skew(axis)
    K2 = K @ K
    s = np.sin(angle)[..., None, None]
    c1 = (1.0 - np.cos(angle))[..., None, None]
    R = np.eye(3) + s * K + c1 * K2
    T = np.zeros(angle.shape + (4, 4))
    T[..., :3, :3] = R
    T[..., :3, 3] = point - R @ point
    T[..., 3, 3] = 1.0
    return T


def _rotation_vector(rotvec) -> np.ndarray:
    """3x3 rotation of a rotation vector (axis * angle), Rodrigues."""
    r = np.asarray(rotvec, dtype=float)
    angle = float(np.linalg.norm(r))
    if angle == 0.0:
        return np.eye(3)
    K = _skew(r / angle)
    return np.eye(3) + math.sin(angle) * K + (1.0 - math.cos(angle)) * (K @ K)


def _rotation_angle(R: np.ndarray) -> float:
    """Angle of a 3x3 rotation, robust for small angles (atan2 of |axial| and trace)."""
    w = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    return math.atan2(0.5 * float(np.linalg.norm(w)), 0.5 * (float(np.trace(R)) - 1.0))


def _pose(R: np.ndarray, t) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = t
    return T


def _rigid_inverse(T: np.ndarray) -> np.ndarray:
    R, t = T[:3, :3], T[:3, 3]
    return _pose(R.T, -R.T @ t)


def _dh_link(d: float, gamma: float, a: float, alpha: float) -> np.ndarray:
    """Tz(d) Rz(gamma) Tx(a) Rx(alpha) (eq. 8), numpy."""
    cg, sg, ca, sa = math.cos(gamma), math.sin(gamma), math.cos(alpha), math.sin(alpha)
    return np.array(
        [
            [cg, -sg * ca, sg * sa, a * cg],
            [sg, cg * ca, -cg * sa, a * sg],
            [0.0, sa, ca, d],
            [0.0, 0.0, 0.0, 1.0],
        ]
    )


def _edm_frame_from_camera(edm: np.ndarray, cam: np.ndarray) -> np.ndarray:
    """The EDM pose with its roll about the ray fixed by the paper's convention (Sec. 3.1.11, eq. 79).

    F_EDM observes only the EDM origin and ray (z), so the rotation of the EDM frame about its ray
    is a convention: x_EDM is the camera x axis projected onto the plane normal to the EDM ray,
    x = (x_CAM - (x_CAM . z) z) / |...|, y = z x x. Keeping it makes `truth` agree with the
    paper's extraction and its method-B evaluation (Table 3), which measure x_EDM this way.
    """
    z, xc = edm[:3, 2], cam[:3, 0]
    x = xc - (xc @ z) * z
    if np.linalg.norm(x) < 1e-6:
        raise ValueError("the camera x axis is parallel to the EDM ray; the EDM frame's x (eq. 79) is undefined")
    x = x / np.linalg.norm(x)
    out = np.eye(4)
    out[:3, 0], out[:3, 1], out[:3, 2], out[:3, 3] = x, np.cross(z, x), z, edm[:3, 3]
    return out


def _as_array(value, name: str) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be a number or an array of numbers, got {value!r}") from exc
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} contains NaN or Inf; pass finite values")
    return arr


def _broadcast(**named) -> Tuple[np.ndarray, ...]:
    arrays = [_as_array(v, k) for k, v in named.items()]
    try:
        return tuple(np.broadcast_arrays(*arrays))
    except ValueError:
        shapes = ", ".join(f"{k} {a.shape}" for k, a in zip(named, arrays))
        raise ValueError(f"cannot broadcast the arguments together: {shapes}") from None


def _copy_camera(c: CameraIntrinsics) -> CameraIntrinsics:
    return CameraIntrinsics(
        fu=c.fu, fv=c.fv, cu=c.cu, cv=c.cv, skew=c.skew, width=c.width, height=c.height
    )


def _default_camera() -> CameraIntrinsics:
    # 1280 x 960 px sensor, f = 2600 px (a field of view of about 28 x 21 degrees), principal
    # point at the image centre with pixel centres at integer coordinates: (W - 1) / 2, (H - 1) / 2.
    return CameraIntrinsics(fu=2600.0, fv=2600.0, cu=639.5, cv=479.5, skew=0.0, width=1280, height=960)


# ---------------------------------------------------------------------------------------------
# noise
# ---------------------------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class GaussianNoise:
    """Zero-mean Gaussian measurement noise of a `VirtualRTS` (standard deviations).

    angle:    rad, added to phi and to theta (independently) as the encoder error of the pointing.
              One error pair is drawn per (phi, theta) pair, i.e. over the broadcast shape of
              phi and theta only, and shared by all distances / pixels measured in that call at
              that pointing.
    distance: m, added to the EDM distance d of `measure_edm` (the camera ray length of
              `backproject` is a geometric choice of the caller, not a measurement: no noise).
    pixel:    px, added to u and to v (independently) in `backproject`.
    seed:     seed of the numpy Generator; a driver with this noise reproduces its sequence of
              measurements exactly (`VirtualRTS.reset_noise` restarts it).
    """

    angle: float = 0.0
    distance: float = 0.0
    pixel: float = 0.0
    seed: int = 0

    def __post_init__(self):
        for name in ("angle", "distance", "pixel"):
            value = getattr(self, name)
            try:
                value = float(value)
            except (TypeError, ValueError):
                raise ValueError(f"GaussianNoise.{name} must be a number, got {value!r}") from None
            if not math.isfinite(value) or value < 0.0:
                raise ValueError(f"GaussianNoise.{name} must be a finite standard deviation >= 0, got {value}")
            object.__setattr__(self, name, value)
        if isinstance(self.seed, bool) or not isinstance(self.seed, (int, np.integer)) or self.seed < 0:
            raise ValueError(f"GaussianNoise.seed must be a non-negative integer, got {self.seed!r}")
        object.__setattr__(self, "seed", int(self.seed))

    @property
    def is_zero(self) -> bool:
        return self.angle == 0.0 and self.distance == 0.0 and self.pixel == 0.0


# ---------------------------------------------------------------------------------------------
# the instrument API shared by the simulators
# ---------------------------------------------------------------------------------------------


class Measurement(NamedTuple):
    """What an instrument reports after turning to a target (like GeoCOM's distance-and-angle
    measurement): the controls hz = phi and v = theta (rad, [0, 2 pi), with the encoder error if
    noise is on), the slope distance (m) from the EDM origin along the ray (with the EDM error),
    the face (1 or 2) and the target's scene name (None for a bare point).
    ``measure_edm(hz, v, slope_distance)`` is the target (noise off)."""

    hz: float
    v: float
    slope_distance: float
    face: int
    target: Optional[str] = None


class ImagePoints(NamedTuple):
    """The scene's targets visible in the camera: their names, pixels (K, 2) (u, v; with pixel
    noise if on) and ray lengths (K,) from the camera centre, in scene order."""

    names: Tuple[str, ...]
    uv: np.ndarray
    distance: np.ndarray


def _wrap(x):
    """Angles in [0, 2 pi)."""
    r = np.mod(x, 2.0 * math.pi)
    return np.where(r >= 2.0 * math.pi, 0.0, r)


def _scalar_angle(value, name: str) -> float:
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a single angle in radians, got {value!r}") from None
    if not math.isfinite(x):
        raise ValueError(f"{name} is NaN or Inf; pass a finite angle in radians")
    return x


def _targets_array(points) -> np.ndarray:
    P = _as_array(points, "target")
    if P.ndim < 1 or P.shape[-1] != 3:
        raise ValueError(f"target must have shape (3,) or (..., 3) (metres), got {P.shape}")
    return P.reshape(-1, 3)


class _InstrumentAPI:
    """Pointing state, faces, targets of a scene, measure and image_points: the instrument-like
    API (see the module docstring). Subclasses provide the noise-free kinematics:
    ``_aim(points (N, 3), face) -> (phi, theta, distance)`` and
    ``_project(phi, theta, points (N, 3)) -> (uv (N, 2), distance (N,), visible (N,))``."""

    def _init_instrument(self, scene: Optional[Scene]) -> None:
        self.scene = Scene() if scene is None else scene
        self._phi, self._theta, self._face = 0.0, 0.5 * math.pi, 1

    # -- noise ---------------------------------------------------------------------------------

    @property
    def noise(self) -> Optional[GaussianNoise]:
        return self._noise

    def reset_noise(self, seed: Optional[int] = None) -> None:
        """Restart the noise generator from `seed` (default: the noise's own seed)."""
        if seed is None:
            seed = self._noise.seed if self._noise is not None else 0
        self._rng = np.random.default_rng(seed)

    def _pointing_noise(self, phi: np.ndarray, theta: np.ndarray):
        if self._noise is None or self._noise.angle == 0.0:
            return phi, theta
        shape = np.broadcast_shapes(np.shape(phi), np.shape(theta))
        ephi = self._rng.normal(0.0, self._noise.angle, size=shape)
        etheta = self._rng.normal(0.0, self._noise.angle, size=shape)
        return phi + ephi, theta + etheta

    # -- scene and pointing state --------------------------------------------------------------

    @property
    def scene(self) -> Scene:
        """The `Scene` of targets (the object itself: targets added to it are measurable)."""
        return self._scene

    @scene.setter
    def scene(self, scene: Scene) -> None:
        if not isinstance(scene, Scene):
            raise ValueError(f"scene must be an rtsceres.scene.Scene, got {type(scene).__name__}")
        self._scene = scene

    @property
    def pointing(self) -> Tuple[float, float]:
        """The current controls (phi, theta) in [0, 2 pi) (noise-free: where the motors are)."""
        return self._phi, self._theta

    @property
    def face(self) -> int:
        """The current face: 1 (face I) or 2 (face II)."""
        return self._face

    def turn_to(self, phi, theta) -> None:
        """Turn to the controls (phi, theta) (rad); the face follows theta: I for theta in [0, pi)
        (mod 2 pi), II otherwise."""
        phi = float(_wrap(_scalar_angle(phi, "phi")))
        theta = float(_wrap(_scalar_angle(theta, "theta")))
        self._phi, self._theta = phi, theta
        self._face = 1 if theta < math.pi else 2

    def change_face(self) -> None:
        """Turn to the other face: (phi + pi, 2 pi - theta) mod 2 pi (Hz + 200 gon, V' = 400 gon - V)."""
        self._phi = float(_wrap(self._phi + math.pi))
        self._theta = float(_wrap(2.0 * math.pi - self._theta))
        self._face = 2 if self._face == 1 else 1

    def measure(self, target) -> Measurement:
        """Turn to `target` (a scene name or a reference-frame point (3,)) in the current face and
        measure angles and distance. The pointing state becomes the aimed controls."""
        name, xyz = self._scene.resolve(target)
        phi, theta, distance = self._aim(xyz.reshape(1, 3), self._face)
        self._phi, self._theta = float(phi[0]), float(theta[0])
        hz, v = self._pointing_noise(phi, theta)
        if self._noise is not None and self._noise.distance > 0.0:
            distance = distance + self._rng.normal(0.0, self._noise.distance, size=distance.shape)
        return Measurement(float(_wrap(hz[0])), float(_wrap(v[0])), float(distance[0]), self._face, name)

    def image_points(self, phi=None, theta=None) -> ImagePoints:
        """Pixels of the scene's targets visible in the camera at (phi, theta) (default: the current
        pointing): in front of the camera and inside the image [-0.5, W - 0.5] x [-0.5, H - 0.5].
        With noise, the pointing (one error pair) and the pixels are perturbed."""
        if (phi is None) != (theta is None):
            raise ValueError("pass both phi and theta, or neither for the current pointing")
        if phi is None:
            phi, theta = self._phi, self._theta
        phi, theta = _scalar_angle(phi, "phi"), _scalar_angle(theta, "theta")
        names, points = self._scene.names, self._scene.coordinates
        if not names:
            return ImagePoints((), np.zeros((0, 2)), np.zeros(0))
        phi_n, theta_n = self._pointing_noise(np.float64(phi), np.float64(theta))
        uv, distance, visible = self._project(float(phi_n), float(theta_n), points)
        uv, distance = uv[visible], distance[visible]
        if self._noise is not None and self._noise.pixel > 0.0:
            uv = uv + self._rng.normal(0.0, self._noise.pixel, size=uv.shape)
        return ImagePoints(tuple(n for n, ok in zip(names, visible) if ok), uv, distance)


# ---------------------------------------------------------------------------------------------
# the instrument
# ---------------------------------------------------------------------------------------------


class VirtualRTS(_InstrumentAPI):
    """A simulated robotic total station with the device API of Sec. 3.1.2 (see module docstring).

    Parameters (keyword-only; metres, radians)
    ----------
    vertical_axis, vertical_axis_point:
        direction (normalised here; about +z) and a point of the standing axis.
    tilting_axis, tilting_axis_point:
        direction (normalised; about +x) and a point of the trunnion axis at phi = 0.
    edm_pose0, cam_pose0:
        4x4 rigid poses of the EDM and camera frames at phi = theta = 0 (default identity). Only
        the EDM's origin and ray (z) are observable; its x axis is set to the camera x projected
        onto the plane normal to the ray (the paper's convention, eq. 79), whatever roll
        `edm_pose0` has.
    camera:
        `rtsceres.CameraIntrinsics` (default: 1280 x 960 px, f = 2600 px, centred).
    noise:
        `GaussianNoise` or None (noise-free).
    name:
        a label for `repr` (presets set it).
    scene:
        a `rtsceres.scene.Scene` of targets for ``measure`` / ``image_points`` (default: empty).
    """

    def __init__(
        self,
        *,
        vertical_axis=(0.0, 0.0, 1.0),
        vertical_axis_point=(0.0, 0.0, 0.0),
        tilting_axis=(1.0, 0.0, 0.0),
        tilting_axis_point=(0.0, 0.0, 0.0),
        edm_pose0=None,
        cam_pose0=None,
        camera: Optional[CameraIntrinsics] = None,
        noise: Optional[GaussianNoise] = None,
        name: str = "custom",
        scene: Optional[Scene] = None,
    ):
        self._a = _unit(vertical_axis, "vertical_axis")
        self._pv = _vector(vertical_axis_point, "vertical_axis_point")
        self._t = _unit(tilting_axis, "tilting_axis")
        self._pt = _vector(tilting_axis_point, "tilting_axis_point")
        if np.linalg.norm(np.cross(self._a, self._t)) < _MIN_AXIS_SINE:
            raise ValueError(
                "tilting_axis is parallel to vertical_axis; an RTS needs two axes about 90 degrees apart"
            )
        cam0 = _rigid(cam_pose0, "cam_pose0")
        self._pose0 = {"edm": _edm_frame_from_camera(_rigid(edm_pose0, "edm_pose0"), cam0), "cam": cam0}
        if camera is None:
            camera = _default_camera()
        if not isinstance(camera, CameraIntrinsics):
            raise ValueError(f"camera must be an rtsceres.CameraIntrinsics, got {type(camera).__name__}")
        self._camera = _copy_camera(camera)
        if noise is not None and not isinstance(noise, GaussianNoise):
            raise ValueError(f"noise must be a GaussianNoise or None, got {type(noise).__name__}")
        self._noise = noise
        self._name = str(name)
        self.reset_noise()
        self._init_instrument(scene)

    # -- constructors ------------------------------------------------------------------------

    @classmethod
    def preset(cls, name: str, *, noise: Optional[GaussianNoise] = None, scene: Optional[Scene] = None) -> "VirtualRTS":
        """A named instrument: one of `PRESETS`.

        "ideal": both tools exactly spherical (eq. 90/91): axes z and x through the origin, tool
            poses identity; camera 1280 x 960 px, f = 2600 px, c = (639.5, 479.5).
        "plt300": shaped after the paper's HILTI PLT 300 (Sec. 4). Assumptions, since the paper
            publishes no physical parameters:
            - the EDM is exactly spherical (Table 4: simplified-model EDM error ~1e-17 m, i.e. the
              device driver converts angles and distance with a spherical model, Sec. 5): ideal
              axes through the origin, EDM pose identity;
            - the camera origin sits 0.3 mm from the EDM origin along -x of the tool frames (along
              the trunnion axis) and 0.3 mm along -y (-v, i.e. above the line of sight when the
              telescope is horizontal), which in the last DH frame of `truth` is Table 2's camera
              tool translation (-0.0003, 0, 0.0003) m;
            - the camera is rotated by Ry(-0.4e-3) Rx(0.12e-3) relative to the EDM (principal ray
              0.4 mrad towards -x and 0.12 mrad towards -y), chosen so that the simplified model's
              camera error at ray length 1 m (the principal point, compared with
              Rz(-phi) Rx(-theta) (0, 0, 1)) is constant and |(-0.7, -0.42, 0)| mm = 0.816 mm
              (Table 4: 8.14e-4 m). It has no roll about x_EDM: the camera x projected onto the
              plane normal to the EDM ray is exactly the spherical model's x, so the simplified
              model's method-B EDM error is round-off, as in Table 4 (3.8e-17 m);
            - intrinsics 1280 x 960 px, fu = fv = 2600 px, no skew, c = (639.5, 479.5).
        """
        if name == "ideal":
            drv = cls(name="ideal", noise=noise, scene=scene)
        elif name == "plt300":
            R = _rotation_vector([0.0, -0.4e-3, 0.0]) @ _rotation_vector([0.12e-3, 0.0, 0.0])
            drv = cls(cam_pose0=_pose(R, [-0.3e-3, -0.3e-3, 0.0]), name="plt300", noise=noise, scene=scene)
        else:
            raise ValueError(f"unknown preset {name!r}; choose one of {', '.join(map(repr, PRESETS))}")
        return drv

    @classmethod
    def random(
        cls,
        seed: int,
        *,
        max_tilt: float = 3e-3,
        max_nonperpendicularity: float = 3e-3,
        max_index: float = 5e-3,
        max_offset: float = 5e-3,
        max_tool_rotation: float = 5e-3,
        focal_range: Tuple[float, float] = (800.0, 4000.0),
        max_skew: float = 0.5,
        max_principal_offset: float = 0.05,
        noise: Optional[GaussianNoise] = None,
        scene: Optional[Scene] = None,
    ) -> "VirtualRTS":
        """A random but physically plausible instrument, reproducible from `seed`.

        Bounds (each drawn uniformly within, directions uniformly):
        - standing-axis tilt from +z <= max_tilt (rad), any azimuth;
        - trunnion axis: Hz orientation at phi = 0 (index) within +-max_index (rad) of East, and a
          non-perpendicularity to the standing axis, asin(t . a), within +-max_nonperpendicularity;
        - the standing axis passes within max_offset (m) of the reference origin
          (``vertical_axis_point`` is its point nearest the origin);
        - ``tilting_axis_point`` is the foot of the axes' common normal on the trunnion axis and
          lies within max_offset of the standing axis point (trunnion height + eccentricity);
        - EDM and camera origins lie within max_offset of ``tilting_axis_point``; the camera's
          rotation from the ideal and the EDM ray's angle to the ideal ray are at most
          max_tool_rotation (rad) (the EDM's roll follows the camera, eq. 79);
        - camera: image size from a list of common sensors, fu uniform in focal_range (px),
          fv within 0.5 % of fu, |skew| <= max_skew (px), principal point within
          max_principal_offset * (W, H) of the centre ((W - 1) / 2, (H - 1) / 2).
        The defaults keep every DH, base and tool translation of `truth` inside the paper's
        +-1 cm optimisation bounds (Sec. 4.3). Larger values are accepted for stress tests.
        """
        named = dict(
            max_tilt=max_tilt,
            max_nonperpendicularity=max_nonperpendicularity,
            max_index=max_index,
            max_offset=max_offset,
            max_tool_rotation=max_tool_rotation,
            max_skew=max_skew,
            max_principal_offset=max_principal_offset,
        )
        for key, value in named.items():
            if not (isinstance(value, (int, float, np.floating, np.integer)) and math.isfinite(value) and value >= 0):
                raise ValueError(f"{key} must be a finite number >= 0, got {value!r}")
        lo, hi = (float(f) for f in focal_range)
        if not (math.isfinite(lo) and math.isfinite(hi) and 0 < lo <= hi):
            raise ValueError(f"focal_range must be (low, high) with 0 < low <= high pixels, got {focal_range!r}")
        rng = np.random.default_rng(seed)

        def direction():
            v = rng.normal(size=3)
            return v / np.linalg.norm(v)

        def ball(radius):
            return direction() * radius * rng.uniform() ** (1.0 / 3.0)

        # standing axis
        tilt, azimuth = rng.uniform(0.0, max_tilt), rng.uniform(0.0, 2.0 * math.pi)
        a = np.array([math.sin(tilt) * math.cos(azimuth), math.sin(tilt) * math.sin(azimuth), math.cos(tilt)])
        pv = ball(max_offset)
        pv = pv - (pv @ a) * a  # the axis point nearest the origin
        # trunnion axis: East made perpendicular to a, turned about a by the index, then tilted
        e = np.array([1.0, 0.0, 0.0]) - a[0] * a
        e = _rotation_vector(a * rng.uniform(-max_index, max_index)) @ (e / np.linalg.norm(e))
        c = rng.uniform(-max_nonperpendicularity, max_nonperpendicularity)
        t = math.cos(c) * e + math.sin(c) * a
        # trunnion point = foot of the common normal: pv + h a + ecc n with n perpendicular to a, t
        n = np.cross(a, t)
        n /= np.linalg.norm(n)
        h_ecc = rng.normal(size=2)
        h_ecc *= max_offset * rng.uniform() ** 0.5 / np.linalg.norm(h_ecc)
        pt = pv + h_ecc[0] * a + h_ecc[1] * n

        def tool():
            R = _rotation_vector(direction() * max_tool_rotation * rng.uniform() ** (1.0 / 3.0))
            return _pose(R, pt + ball(max_offset))

        edm, cam = tool(), tool()
        sizes = [(640, 480), (1024, 768), (1280, 960), (1600, 1200), (1920, 1080), (2048, 1536), (2592, 1944)]
        W, H = sizes[rng.integers(len(sizes))]
        fu = rng.uniform(lo, hi)
        camera = CameraIntrinsics(
            fu=fu,
            fv=fu * rng.uniform(0.995, 1.005),
            cu=(W - 1) / 2.0 + rng.uniform(-1.0, 1.0) * max_principal_offset * W,
            cv=(H - 1) / 2.0 + rng.uniform(-1.0, 1.0) * max_principal_offset * H,
            skew=rng.uniform(-max_skew, max_skew),
            width=W,
            height=H,
        )
        return cls(
            vertical_axis=a,
            vertical_axis_point=pv,
            tilting_axis=t,
            tilting_axis_point=pt,
            edm_pose0=edm,
            cam_pose0=cam,
            camera=camera,
            noise=noise,
            name=f"random(seed={seed})",
            scene=scene,
        )

    def with_noise(self, noise: Optional[GaussianNoise]) -> "VirtualRTS":
        """A copy of this instrument with `noise` (None: noise-free), its generator freshly seeded
        (with a copy of the scene and the same pointing state)."""
        other = copy.copy(self)
        if noise is not None and not isinstance(noise, GaussianNoise):
            raise ValueError(f"noise must be a GaussianNoise or None, got {type(noise).__name__}")
        other._noise = noise
        other.reset_noise()
        return other

    # -- physical description ----------------------------------------------------------------

    @property
    def name(self) -> str:
        return self._name

    @property
    def vertical_axis(self) -> np.ndarray:
        return self._a.copy()

    @property
    def vertical_axis_point(self) -> np.ndarray:
        return self._pv.copy()

    @property
    def tilting_axis(self) -> np.ndarray:
        """Direction of the trunnion axis at phi = 0."""
        return self._t.copy()

    @property
    def tilting_axis_point(self) -> np.ndarray:
        """A point of the trunnion axis at phi = 0."""
        return self._pt.copy()

    @property
    def edm_pose0(self) -> np.ndarray:
        return self._pose0["edm"].copy()

    @property
    def cam_pose0(self) -> np.ndarray:
        return self._pose0["cam"].copy()

    @property
    def camera(self) -> CameraIntrinsics:
        """The intrinsics the device API reports (a copy): K, principal_point, width, height."""
        return _copy_camera(self._camera)

    @property
    def vertical_axis_tilt(self) -> float:
        """Angle (rad) between the standing axis and the reference +z (Up)."""
        return math.atan2(math.hypot(self._a[0], self._a[1]), self._a[2])

    @property
    def nonperpendicularity(self) -> float:
        """asin(t . a) (rad): the trunnion axis' deviation from perpendicular to the standing axis."""
        return math.asin(max(-1.0, min(1.0, float(self._t @ self._a))))

    @property
    def axis_offset(self) -> float:
        """Length (m) of the common normal of the two axes (0 if they intersect)."""
        n = np.cross(self._a, self._t)
        return abs(float((self._pt - self._pv) @ n)) / float(np.linalg.norm(n))

    # -- the instrument's kinematics (its own implementation) --------------------------------

    def pose(self, tool: str, phi, theta) -> np.ndarray:
        """True pose A(phi) B(theta) pose0 of tool "edm" or "cam", shape (..., 4, 4). Noise-free.

        Not part of the device API of Sec. 3.1.2 (a real instrument does not report it); for tests
        and visualisation.
        """
        if tool not in self._pose0:
            raise ValueError(f"unknown tool {tool!r}; the instrument has 'edm' and 'cam'")
        phi, theta = _broadcast(phi=phi, theta=theta)
        return self._pose(tool, phi, theta)

    def _pose(self, tool: str, phi: np.ndarray, theta: np.ndarray) -> np.ndarray:
        A = _rotation_about_line(self._a, self._pv, -phi)
        B = _rotation_about_line(self._t, self._pt, -theta)
        return A @ B @ self._pose0[tool]

    def measure_edm(self, phi, theta, d) -> np.ndarray:
        """F_EDM (eq. 11): the point at distance d (m) along the EDM ray, in the reference frame.

        phi, theta, d broadcast like numpy; scalars give shape (3,), arrays (..., 3). With noise,
        the pointing and the distance are perturbed (see `GaussianNoise`).
        """
        phi_a, theta_a, d_a = _as_array(phi, "phi"), _as_array(theta, "theta"), _as_array(d, "d")
        _, _, d_b = _broadcast(phi=phi_a, theta=theta_a, d=d_a)  # validates, gives the full shape
        phi_n, theta_n = self._pointing_noise(phi_a, theta_a)  # one error pair per pointing
        phi_b, theta_b = np.broadcast_to(phi_n, d_b.shape), np.broadcast_to(theta_n, d_b.shape)
        if self._noise is not None and self._noise.distance > 0.0:
            d_b = d_b + self._rng.normal(0.0, self._noise.distance, size=d_b.shape)
        T = self._pose("edm", phi_b, theta_b)
        return T[..., :3, 3] + d_b[..., None] * T[..., :3, 2]

    def backproject(self, phi, theta, u, v, d) -> np.ndarray:
        """F_CAM (eq. 12, 96): the point at ray length d (m) from the camera centre on the view ray
        of pixel (u, v), in the reference frame.

        The camera-frame direction is K^-1 [u, v, 1] normalised. All arguments broadcast; scalars
        give shape (3,), arrays (..., 3). With noise, the pointing and the pixel are perturbed.
        """
        args = {k: _as_array(x, k) for k, x in dict(phi=phi, theta=theta, u=u, v=v, d=d).items()}
        _, _, u_b, v_b, d_b = _broadcast(**args)
        phi_n, theta_n = self._pointing_noise(args["phi"], args["theta"])  # one error pair per pointing
        phi_b, theta_b = np.broadcast_to(phi_n, d_b.shape), np.broadcast_to(theta_n, d_b.shape)
        if self._noise is not None and self._noise.pixel > 0.0:
            u_b = u_b + self._rng.normal(0.0, self._noise.pixel, size=u_b.shape)
            v_b = v_b + self._rng.normal(0.0, self._noise.pixel, size=v_b.shape)
        c = self._camera
        # K^-1 [u v 1]: K is upper triangular, so y first, then x.
        y = (v_b - c.cv) / c.fv
        x = (u_b - c.cu - c.skew * y) / c.fu
        ray = np.stack([x, y, np.ones_like(x)], axis=-1)
        ray /= np.linalg.norm(ray, axis=-1, keepdims=True)
        T = self._pose("cam", phi_b, theta_b)
        return T[..., :3, 3] + d_b[..., None] * np.einsum("...ij,...j->...i", T[..., :3, :3], ray)

    # -- aiming and imaging with the physical kinematics (for the instrument API) -------------

    def _aim_residual(self, tool: str, P: np.ndarray, phi: np.ndarray, theta: np.ndarray):
        """Residual f = (x0 . l, y0 . l) / (z0 . l) (the tangents of the pointing error), its
        Jacobian (N, 2, 2) and z0 . l, with l = B(theta)^-1 A(phi)^-1 p - o0 the target relative
        to the tool origin o0 in the phi = theta = 0 configuration (axes x0, y0, z0 of pose0):
        A(phi)^-1 p = p_v + R(a, phi) (p - p_v), d/dphi = a x (A^-1 p - p_v), and likewise for B."""
        pose0 = self._pose0[tool]
        o0, E = pose0[:3, 3], pose0[:3, :3]
        A = _rotation_about_line(self._a, self._pv, phi)  # A(phi)^-1 = rotation by +phi
        q1 = np.einsum("nij,nj->ni", A[:, :3, :3], P) + A[:, :3, 3]
        dq1 = np.cross(self._a, q1 - self._pv)
        B = _rotation_about_line(self._t, self._pt, theta)
        q2 = np.einsum("nij,nj->ni", B[:, :3, :3], q1) + B[:, :3, 3]
        g = (q2 - o0) @ E  # (x0 . l, y0 . l, z0 . l)
        g_phi = np.einsum("nij,nj->ni", B[:, :3, :3], dq1) @ E
        g_theta = np.cross(self._t, q2 - self._pt) @ E
        w = g[:, 2]
        f = g[:, :2] / w[:, None]
        J = np.empty((len(P), 2, 2))
        J[:, :, 0] = (g_phi[:, :2] - f * g_phi[:, 2:3]) / w[:, None]
        J[:, :, 1] = (g_theta[:, :2] - f * g_theta[:, 2:3]) / w[:, None]
        return f, J, w

    def _aim(self, P: np.ndarray, face: int, tool: str = "edm"):
        """The controls (phi, theta) (N,) that put the targets P (N, 3) on the ray (z) of `tool`, in
        `face`, and the ray lengths: the instrument's own inverse kinematics, independent of the
        C++ model. Spherical start about the trunnion-axis point (phi = atan2(E, N),
        theta = acos(H / r); face II: (phi + pi, 2 pi - theta)), then damped Newton with the
        analytic Jacobian of `_aim_residual`, vectorised over the targets."""
        P = _targets_array(P)
        n = len(P)
        # Every tool origin lies within |o0 - p_t| + |p_t - c| of c, the foot of p_t on the standing
        # axis (A fixes c, B fixes p_t): the instrument's offset radius.
        centre = self._pv + ((self._pt - self._pv) @ self._a) * self._a
        radius = max(float(np.linalg.norm(T[:3, 3] - self._pt)) for T in self._pose0.values())
        radius += float(np.linalg.norm(self._pt - centre))
        r_centre = np.linalg.norm(P - centre, axis=-1)
        close = np.flatnonzero(~(r_centre > radius + _AIM_MIN_RANGE))
        if close.size:
            i = int(close[0])
            raise ValueError(
                f"target {i} at {P[i].tolist()} is {r_centre[i]:.6g} m from the instrument centre, inside its "
                f"offset radius ({radius:.6g} m): it cannot be aimed at"
            )
        rel = P - self._pt
        r = np.linalg.norm(rel, axis=-1)
        phi = np.arctan2(rel[:, 0], rel[:, 1])
        theta = np.arccos(np.clip(rel[:, 2] / r, -1.0, 1.0))
        if face == 2:
            phi, theta = phi + math.pi, 2.0 * math.pi - theta
        scale = np.linalg.norm(P, axis=-1) + float(np.linalg.norm(self._pv))
        f, J, w = self._aim_residual(tool, P, phi, theta)
        converged = np.zeros(n, dtype=bool)
        active = w > 0.0
        for _ in range(_AIM_MAX_ITERATIONS):
            idx = np.flatnonzero(active & ~converged)
            if idx.size == 0:
                break
            Ji, fi = J[idx], f[idx]
            det = Ji[:, 0, 0] * Ji[:, 1, 1] - Ji[:, 0, 1] * Ji[:, 1, 0]
            det = np.where(np.abs(det) > 1e-300, det, 1e-300)
            dq = -np.stack(
                [(Ji[:, 1, 1] * fi[:, 0] - Ji[:, 0, 1] * fi[:, 1]) / det,
                 (-Ji[:, 1, 0] * fi[:, 0] + Ji[:, 0, 0] * fi[:, 1]) / det], axis=-1)
            big = np.abs(dq).max(axis=-1)
            dq *= np.where(big > _AIM_MAX_STEP, _AIM_MAX_STEP / np.maximum(big, 1e-300), 1.0)[:, None]
            norm = np.linalg.norm(fi, axis=-1)
            t = np.ones(idx.size)
            pending = np.ones(idx.size, dtype=bool)
            for _ in range(_AIM_MAX_HALVINGS + 1):
                k = np.flatnonzero(pending)
                if k.size == 0:
                    break
                j = idx[k]
                ft, Jt, wt = self._aim_residual(tool, P[j], phi[j] + t[k] * dq[k, 0], theta[j] + t[k] * dq[k, 1])
                nt = np.linalg.norm(ft, axis=-1)
                floor = _AIM_FLOOR_ULPS * np.finfo(float).eps * (1.0 + scale[j] / np.abs(wt))
                ok = (wt > 0.0) & ((nt < norm[k]) | (nt <= floor))
                acc = k[ok]
                ja = idx[acc]
                phi[ja] += t[acc] * dq[acc, 0]
                theta[ja] += t[acc] * dq[acc, 1]
                f[ja], J[ja], w[ja] = ft[ok], Jt[ok], wt[ok]
                converged[ja] = t[acc] * np.abs(dq[acc]).max(axis=-1) <= _AIM_STEP_TOLERANCE
                pending[acc] = False
                t[k[~ok]] *= 0.5
            active[idx[pending]] = False  # no descent: give up on those
        floor = _AIM_FLOOR_ULPS * np.finfo(float).eps * (1.0 + scale / np.abs(w))
        good = converged & (w > 0.0) & (np.linalg.norm(f, axis=-1) <= np.maximum(_AIM_RESIDUAL_TOLERANCE, floor))
        bad = np.flatnonzero(~good)
        if bad.size:
            i = int(bad[0])
            raise ValueError(
                f"target {i} at {P[i].tolist()} cannot be aimed at in face {face}: no controls put it on the "
                f"{tool} ray (Newton did not converge; it is probably in the critical region near the zenith "
                "or nadir, where a collimation error leaves a cone of unreachable directions)"
            )
        return _wrap(phi), _wrap(theta), w

    def _project(self, phi: float, theta: float, points: np.ndarray):
        """Pixels (N, 2) (NaN behind the camera), ray lengths (N,) and visibility of points in the
        camera at (phi, theta), with the instrument's own pose and pinhole K."""
        T = self._pose("cam", np.asarray(phi, dtype=float), np.asarray(theta, dtype=float))
        l = (points - T[:3, 3]) @ T[:3, :3]
        distance = np.linalg.norm(l, axis=-1)
        front = l[:, 2] > 0.0
        c = self._camera
        with np.errstate(divide="ignore", invalid="ignore"):
            x, y = l[:, 0] / l[:, 2], l[:, 1] / l[:, 2]
        uv = np.stack([c.fu * x + c.skew * y + c.cu, c.fv * y + c.cv], axis=-1)
        uv[~front] = np.nan
        visible = front.copy()
        if c.width > 0 and c.height > 0:
            with np.errstate(invalid="ignore"):
                visible &= (uv[:, 0] >= -0.5) & (uv[:, 0] <= c.width - 0.5)
                visible &= (uv[:, 1] >= -0.5) & (uv[:, 1] <= c.height - 0.5)
        return uv, distance, visible

    # -- the exact DH model ------------------------------------------------------------------

    def dh_frames(self) -> Dict[str, np.ndarray]:
        """The DH construction behind `truth` (4x4 poses at phi = theta = 0, reference frame).

        Returns {"base": M_B = frame 1, "frame2": frame 2 built directly from the axes,
        "q1": foot of the common normal on axis 1, "q2": its foot on axis 2, "d1": d_1}.

        Derivation (standard DH, M_{i,i+1} = Tz(d_i) Rz(gamma_i) Tx(a_i) Rx(alpha_i)):

        1. Joint 1. M_B M_12(phi) = M_B Rz(phi) Tz(d_1) Rz(gamma_1) Tx(a_1) Rx(alpha_1), because Rz
           and Tz commute, and M_B Rz(phi) M_B^-1 is the rotation by +phi about the line through
           o_1 with direction z_1. The instrument turns by -phi about the standing axis a, which
           is the rotation by +phi about -a: so z_1 = -a and o_1 is any point of the standing axis;
           we take the one nearest the reference origin, o_1 = p_v - (p_v . a) a. x_1 is free (it
           trades against gamma_1): East projected perpendicular to z_1, y_1 = z_1 x x_1. For the
           ideal instrument M_B = Rx(pi) (eq. 87).
        2. Joint 2. Likewise z_2 = -t (the telescope turns by -theta about t at phi = 0), and then
           A(phi) M_B M_12(0) Rz(theta) = A(phi) B(theta) M_B M_12(0) if frame 2's origin o_2
           lies on the trunnion axis.
        3. Frame 2 must satisfy the DH conditions: x_2 perpendicular to z_1 and z_2 and
           intersecting axis 1. x_2 = (z_1 x z_2) / |z_1 x z_2|, the direction of the common
           normal; defined also when the axes intersect (where the normal has zero length and
           (q2 - q1)/|q2 - q1| would be undefined). The feet q1 = o_1 + s z_1, q2 = p_t + u z_2
           of the common normal follow from eq. 37-39 with unit directions (a = c = 1):
           b = z_1 . z_2, w = o_1 - p_t, d = z_1 . w, e = z_2 . w,
           s = (b e - d) / (1 - b^2), u = (e - b d) / (1 - b^2).
           Since Tz(d) Rz(gamma) Tx(a) Rx(alpha) moves the origin by d z_1 + a x_2 (DESIGN.md,
           eq. 49 done right): o_2 = o_1 + d_1 z_1 + a_1 x_2 = q2 with
           d_1 = s, a_1 = (q2 - q1) . x_2 (signed), gamma_1 = atan2(x_2 . y_1, x_2 . x_1) (the
           angle from x_1 to x_2 about z_1), alpha_1 = atan2(|z_1 x z_2|, z_1 . z_2) (from z_1 to
           z_2 about x_2). Frame 2 = [x_2, z_2 x x_2, z_2, q2]. Ideal: gamma_1 = -pi/2,
           alpha_1 = pi/2 (eq. 85).
        4. Joint 2's link is pure rotation: frame 3 = frame 2 at theta = 0, i.e. d_2 = a_2 =
           alpha_2 = gamma_offset_2 = 0 and M_23(theta) = Rz(theta) (eq. 86).
        5. Tools: M_T = (M_B M_12(0) M_23(0))^-1 pose0, so that at phi = theta = 0 the modelled
           tool frames coincide with the physical ones, and by 1-2 at every (phi, theta).
        """
        a, t, pv, pt = self._a, self._t, self._pv, self._pt
        z1, z2 = -a, -t
        o1 = pv - (pv @ a) * a
        east = np.array([1.0, 0.0, 0.0])
        x1 = east - (east @ z1) * z1
        if np.linalg.norm(x1) < 1e-6:  # standing axis along East: not an RTS, but stay defined
            north = np.array([0.0, 1.0, 0.0])
            x1 = north - (north @ z1) * z1
        x1 /= np.linalg.norm(x1)
        y1 = np.cross(z1, x1)
        base = np.eye(4)
        base[:3, 0], base[:3, 1], base[:3, 2], base[:3, 3] = x1, y1, z1, o1
        n = np.cross(z1, z2)
        x2 = n / np.linalg.norm(n)
        b = float(z1 @ z2)
        w = o1 - pt
        dd, ee = float(z1 @ w), float(z2 @ w)
        den = 1.0 - b * b
        s = (b * ee - dd) / den
        u = (ee - b * dd) / den
        q1, q2 = o1 + s * z1, pt + u * z2
        frame2 = np.eye(4)
        frame2[:3, 0], frame2[:3, 1], frame2[:3, 2], frame2[:3, 3] = x2, np.cross(z2, x2), z2, q2
        return {"base": base, "frame2": frame2, "q1": q1, "q2": q2, "d1": s}

    @property
    def truth(self) -> KinematicModel:
        """The exact `rtsceres.KinematicModel` of this instrument (noise-free), derived in closed
        form from the physical axes (see `dh_frames` for the derivation). Tools "edm" and "cam",
        cameras {"cam": intrinsics}."""
        f = self.dh_frames()
        base, q1, q2 = f["base"], f["q1"], f["q2"]
        x1, y1, z1 = base[:3, 0], base[:3, 1], base[:3, 2]
        x2, z2 = f["frame2"][:3, 0], f["frame2"][:3, 2]
        j1 = DHJoint(
            d=float(f["d1"]),
            gamma_offset=math.atan2(float(x2 @ y1), float(x2 @ x1)),
            a=float((q2 - q1) @ x2),
            alpha=math.atan2(float(np.linalg.norm(np.cross(z1, z2))), float(z1 @ z2)),
        )
        j2 = DHJoint(d=0.0, gamma_offset=0.0, a=0.0, alpha=0.0)
        flange0 = base @ _dh_link(j1.d, j1.gamma_offset, j1.a, j1.alpha) @ _dh_link(0.0, 0.0, 0.0, 0.0)
        inv = _rigid_inverse(flange0)
        tools = {k: inv @ T for k, T in self._pose0.items()}
        return KinematicModel(base=base, joints=[j1, j2], tools=tools, cameras={"cam": _copy_camera(self._camera)})

    # -- misc ----------------------------------------------------------------------------------

    def __copy__(self) -> "VirtualRTS":
        # an independent instrument: own arrays, own camera, and a copy of the noise generator's
        # state (both continue with the same sequence but do not disturb each other)
        other = VirtualRTS.__new__(VirtualRTS)
        other.__dict__.update(self.__dict__)
        other._pose0 = {k: v.copy() for k, v in self._pose0.items()}
        other._camera = _copy_camera(self._camera)
        other._rng = copy.deepcopy(self._rng)
        other._scene = self._scene.copy()
        return other

    def __deepcopy__(self, memo) -> "VirtualRTS":
        return self.__copy__()

    def __repr__(self) -> str:
        def g(x):
            return f"{x:.3g}"

        tools = []
        for k in ("edm", "cam"):
            T = self._pose0[k]
            tools.append(
                f"{k}_offset={g(float(np.linalg.norm(T[:3, 3] - self._pt)))} m, "
                f"{k}_rotation={g(_rotation_angle(T[:3, :3]))} rad"
            )
        c = self._camera
        return (
            f"VirtualRTS({self._name}: vertical_axis_tilt={g(self.vertical_axis_tilt)} rad, "
            f"nonperpendicularity={g(self.nonperpendicularity)} rad, axis_offset={g(self.axis_offset)} m, "
            f"{', '.join(tools)}, camera={c.width}x{c.height} px f=({g(c.fu)}, {g(c.fv)}) "
            f"c=({g(c.cu)}, {g(c.cv)}) skew={g(c.skew)}, noise={self._noise!r})"
        )


# ---------------------------------------------------------------------------------------------
# a simulator on any kinematic model
# ---------------------------------------------------------------------------------------------


class ModelRTS(_InstrumentAPI):
    """A simulated instrument driven by any two-joint `KinematicModel` (the truth, an extracted or
    optimised model, the simplified spherical model): the device API of Sec. 3.1.2
    (``measure_edm``, ``backproject``, ``camera``, so `rtsceres.record` accepts it) and the
    instrument API of `VirtualRTS` (``turn_to``, ``face``, ``change_face``, ``measure``,
    ``image_points``) on a `rtsceres.scene.Scene`, aiming with ``KinematicModel.aim`` (C++).

    model: the kinematic model (copied); edm_tool / cam_tool: its tool names (the camera tool needs
    intrinsics for ``backproject`` / ``image_points`` / ``camera``); noise: `GaussianNoise` or
    None, with the same meaning as for `VirtualRTS`; scene: `Scene` (default empty).
    """

    def __init__(
        self,
        model: KinematicModel,
        *,
        scene: Optional[Scene] = None,
        noise: Optional[GaussianNoise] = None,
        edm_tool: str = "edm",
        cam_tool: str = "cam",
        name: str = "model",
    ):
        if not isinstance(model, KinematicModel):
            raise ValueError(f"model must be an rtsceres.KinematicModel, got {type(model).__name__}")
        if model.dof != 2:
            raise ValueError(f"a total station model has 2 joints (phi, theta); this one has {model.dof}")
        if edm_tool not in model.tools:
            raise ValueError(f"the model has no tool {edm_tool!r}; it has {', '.join(model.tools) or '(none)'}")
        if noise is not None and not isinstance(noise, GaussianNoise):
            raise ValueError(f"noise must be a GaussianNoise or None, got {type(noise).__name__}")
        self._model = model.copy()
        self._edm, self._cam = str(edm_tool), str(cam_tool)
        self._noise = noise
        self._name = str(name)
        self.reset_noise()
        self._init_instrument(scene)

    @property
    def model(self) -> KinematicModel:
        """The kinematic model (a copy)."""
        return self._model.copy()

    @property
    def name(self) -> str:
        return self._name

    @property
    def camera(self) -> CameraIntrinsics:
        """The intrinsics of the camera tool (a copy)."""
        cameras = self._model.cameras
        if self._cam not in cameras:
            raise ValueError(f"the model has no camera intrinsics for tool {self._cam!r}")
        return _copy_camera(cameras[self._cam])

    def with_noise(self, noise: Optional[GaussianNoise]) -> "ModelRTS":
        """A copy of this simulator with `noise`, its generator freshly seeded (and a copy of the scene)."""
        other = ModelRTS(self._model, scene=self._scene.copy(), noise=noise, edm_tool=self._edm,
                         cam_tool=self._cam, name=self._name)
        other._phi, other._theta, other._face = self._phi, self._theta, self._face
        return other

    def measure_edm(self, phi, theta, d) -> np.ndarray:
        """F_EDM (eq. 11) of the model, with the noise of `GaussianNoise` like `VirtualRTS.measure_edm`."""
        phi_a, theta_a, d_a = _as_array(phi, "phi"), _as_array(theta, "theta"), _as_array(d, "d")
        _, _, d_b = _broadcast(phi=phi_a, theta=theta_a, d=d_a)
        phi_n, theta_n = self._pointing_noise(phi_a, theta_a)
        phi_b, theta_b = np.broadcast_to(phi_n, d_b.shape), np.broadcast_to(theta_n, d_b.shape)
        if self._noise is not None and self._noise.distance > 0.0:
            d_b = d_b + self._rng.normal(0.0, self._noise.distance, size=d_b.shape)
        return self._model.edm_point(phi_b, theta_b, d_b, tool=self._edm)

    def backproject(self, phi, theta, u, v, d) -> np.ndarray:
        """F_CAM (eq. 12, 96) of the model, with noise like `VirtualRTS.backproject`."""
        args = {k: _as_array(x, k) for k, x in dict(phi=phi, theta=theta, u=u, v=v, d=d).items()}
        _, _, u_b, v_b, d_b = _broadcast(**args)
        phi_n, theta_n = self._pointing_noise(args["phi"], args["theta"])
        phi_b, theta_b = np.broadcast_to(phi_n, d_b.shape), np.broadcast_to(theta_n, d_b.shape)
        if self._noise is not None and self._noise.pixel > 0.0:
            u_b = u_b + self._rng.normal(0.0, self._noise.pixel, size=u_b.shape)
            v_b = v_b + self._rng.normal(0.0, self._noise.pixel, size=v_b.shape)
        return self._model.backproject(phi_b, theta_b, u_b, v_b, d_b, tool=self._cam)

    def _aim(self, P: np.ndarray, face: int):
        phi, theta, distance = self._model.aim(_targets_array(P), tool=self._edm, face=face)
        return np.asarray(phi), np.asarray(theta), np.asarray(distance)

    def _project(self, phi: float, theta: float, points: np.ndarray):
        r = self._model.project(phi, theta, points, tool=self._cam)
        return np.stack([r.u, r.v], axis=-1), np.asarray(r.distance), np.asarray(r.visible)

    def __copy__(self) -> "ModelRTS":
        other = ModelRTS.__new__(ModelRTS)
        other.__dict__.update(self.__dict__)
        other._model = self._model.copy()
        other._rng = copy.deepcopy(self._rng)
        other._scene = self._scene.copy()
        return other

    def __deepcopy__(self, memo) -> "ModelRTS":
        return self.__copy__()

    def __repr__(self) -> str:
        return f"ModelRTS({self._name}: {self._model!r}, {len(self._scene)} targets, noise={self._noise!r})"
