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
theta; `face_of`). ``change_face()`` turns to `other_face`: (phi + pi, 2 pi - theta) mod 2 pi
(Hz + 200 gon, V_II = 400 gon - V_I; the paper's phi - pi, -theta is the same modulo 2 pi); on an imperfect
instrument that pointing is near, not on, the previous line of sight. ``measure`` aims exactly in
the current face, so the two faces of one target show the classic two-face signature of the
instrument's errors: with a collimation error c (the EDM ray tilted by c from the perpendicular to
the tilting axis towards its -t end: z_EDM . t = -sin c, t = ``tilting_axis``) and a tilting-axis
error i (t raised by i out of the plane perpendicular to the standing axis a: asin(t . a) = i,
``nonperpendicularity``), (hz_I - (hz_II - pi)) / 2 = c / sin V + i cot V to first order.

The classic instrument errors (surveying terms)
-----------------------------------------------
Instead of axes and poses an instrument can be described by the errors a surveyor calibrates
(constructor keywords, radians and metres; definitions, formulas and signs in
`rtsceres.instrument_errors`): ``collimation`` c, ``tilt_axis`` i, ``vertical_index``,
``vertical_axis_tilt`` (the compensator's residual) with ``vertical_axis_tilt_direction``,
``edm_constant``, ``eccentricity`` (of the line of sight), ``axis_offset`` (of the tilting axis),
``camera_offset`` and ``camera_rotation`` (relative to the telescope). Signs: readings = truth +
error, i.e. Hz_I = Hz + c / sin V + i cot V (c > 0: the line of sight points left of the
perpendicular to the tilting axis in face I; i > 0: the right end of the tilting axis is high),
V_read = V + vertical_index, d_read = d + edm_constant. They are translated, in closed form,
into the physical description above, and ``driver.instrument`` (an `InstrumentErrors`) reads
them back from it; ``VirtualRTS.preset("survey")`` is a 1" instrument with typical values.

Noise
-----
`GaussianNoise` (angles, EDM, pixels) or the richer `NoiseModel` (angles in arc seconds or mgon,
EDM a mm + b ppm, pixels, isotropic coordinate noise, the API's output quantisation, gross errors
at a given rate; "survey" = `NoiseModel.survey()`) perturbs, inside each call, the pointing
(phi, theta) by the encoder error, the EDM distance and the pixel, then the returned points; all
from one seeded numpy Generator (`reset_noise`). `truth` is always noise-free. ``measure`` aims
exactly and reports the controls with the encoder error and the distance with the EDM error
(rounded to the quanta, with gross distance errors).

Zoom levels
-----------
``zooms=[(intrinsics, pose), ...]`` gives the camera several zoom levels (the paper's device has
seven), each with its own intrinsics and camera pose; the tools "cam@zoom1" .. "cam@zoomK" of
`truth` and `pose` (zoom 1 is also "cam"), ``backproject(..., zoom=k)``, a settable current
``zoom`` that ``camera``, ``backproject`` and ``image_points`` use, ``zoom_camera(k)``. See
`rtsceres.zoom` for recording, extraction and refinement per zoom.

Input checks: control angles beyond two turns (|angle| > 4 pi) are rejected as degrees or gon
passed as radians; instrument errors above 0.1 rad or a few cm as arc seconds or millimetres
passed as radians or metres. Arguments are copied, never modified (only the `Scene` is shared
on purpose: targets added to it become measurable).
"""

from __future__ import annotations

import copy
import dataclasses
import math
import types
from typing import Dict, NamedTuple, Optional, Tuple

import numpy as np

from rtsceres._core import CameraIntrinsics, DHJoint, KinematicModel
from rtsceres.instrument_errors import InstrumentErrors, errors_from_geometry
from rtsceres.scene import Scene

__all__ = [
    "GaussianNoise",
    "NoiseModel",
    "VirtualRTS",
    "ModelRTS",
    "Measurement",
    "ImagePoints",
    "CameraMount",
    "PRESETS",
    "SURVEY_ERRORS",
    "MAX_CONTROL_ANGLE",
    "other_face",
    "face_of",
    "survey_zooms",
    "zoom_tool",
]

#: Names accepted by `VirtualRTS.preset`.
PRESETS = ("ideal", "plt300", "survey")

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
        fu=c.fu, fv=c.fv, cu=c.cu, cv=c.cv, skew=c.skew, width=c.width, height=c.height, distortion=c.distortion
    )


def _default_camera() -> CameraIntrinsics:
    # 1280 x 960 px sensor, f = 2600 px (a field of view of about 28 x 21 degrees), principal
    # point at the image centre with pixel centres at integer coordinates: (W - 1) / 2, (H - 1) / 2.
    return CameraIntrinsics(fu=2600.0, fv=2600.0, cu=639.5, cv=479.5, skew=0.0, width=1280, height=960)


# ---------------------------------------------------------------------------------------------
# angles, instrument errors, zoom levels, faces
# ---------------------------------------------------------------------------------------------

#: Control angles beyond +-4 pi rad (two turns) are rejected: they are surely degrees or gon
#: passed as radians (the API accepts any angle within two turns and wraps it).
MAX_CONTROL_ANGLE = 4.0 * math.pi
_MAX_ANGLE = MAX_CONTROL_ANGLE
# Instrument errors are small; an angle above this (rad, 5.7 degrees) is arc seconds, mgon or
# degrees passed as radians, a length above _MAX_ERROR_LENGTH (m) millimetres passed as metres.
_MAX_ERROR_ANGLE = 0.1
_MAX_ERROR_LENGTH = {"edm_constant": 0.1, "eccentricity": 0.05, "axis_offset": 0.05, "camera_offset": 0.2}
#: The most zoom levels an instrument may have.
_MAX_ZOOMS = 64


def _angles(value, name: str) -> np.ndarray:
    """_as_array for control angles, rejecting |angle| > 4 pi (degrees passed as radians)."""
    arr = _as_array(value, name)
    if arr.size:
        big = float(np.max(np.abs(arr)))
        if big > _MAX_ANGLE:
            raise ValueError(
                f"{name} has an angle of {big:.6g} rad, more than two turns (4 pi): degrees or gon passed as "
                f"radians? convert with rtsceres.units.to_radians(value, 'deg')"
            )
    return arr


def _error_angle(value, name: str, limit: float = _MAX_ERROR_ANGLE) -> float:
    if value is None:
        return 0.0
    if isinstance(value, bool):
        raise ValueError(f"{name} must be an angle in radians, got {value!r}")
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be an angle in radians, got {value!r}") from None
    if not math.isfinite(x):
        raise ValueError(f"{name} is NaN or Inf; pass a finite angle in radians")
    if abs(x) > limit:
        raise ValueError(
            f"{name} = {x!r} rad is implausibly large for an instrument error (|{name}| <= {limit} rad): arc "
            f"seconds or mgon passed as radians? use rtsceres.units.to_radians({x!r}, 'arcsec')"
        )
    return x


def _error_length(value, name: str) -> float:
    if value is None:
        return 0.0
    if isinstance(value, bool):
        raise ValueError(f"{name} must be a length in metres, got {value!r}")
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a length in metres, got {value!r}") from None
    if not math.isfinite(x):
        raise ValueError(f"{name} is NaN or Inf; pass a finite length in metres")
    limit = _MAX_ERROR_LENGTH[name]
    if abs(x) > limit:
        raise ValueError(
            f"{name} = {x!r} m is implausibly large for an instrument error (<= {limit} m): "
            f"millimetres passed as metres? {x!r} mm is {x * 1e-3!r} m"
        )
    return x


def _error_lengths(value, name: str, n: int, angle: bool = False) -> np.ndarray:
    if value is None:
        return np.zeros(n)
    try:
        v = np.array(value, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be {n} numbers, got {value!r}") from None
    if v.shape != (n,):
        raise ValueError(f"{name} must be {n} numbers, got {v.size}")
    if not np.all(np.isfinite(v)):
        raise ValueError(f"{name} contains NaN or Inf: {v.tolist()}")
    for x in v:
        _error_angle(x, name) if angle else _error_length(x, name)
    return v


def _east_perpendicular(a: np.ndarray) -> np.ndarray:
    """East made perpendicular to the standing axis a (North if a lies along East)."""
    e = np.array([1.0, 0.0, 0.0]) - a[0] * a
    if np.linalg.norm(e) < 1e-6:
        e = np.array([0.0, 1.0, 0.0]) - a[1] * a
    return e / np.linalg.norm(e)


def _common_normal_foot(a: np.ndarray, pa: np.ndarray, t: np.ndarray, pt: np.ndarray) -> np.ndarray:
    """The foot, on the line (pt, t), of the common normal with the line (pa, a); unit directions."""
    b = float(a @ t)
    r = pa - pt
    d, e = float(a @ r), float(t @ r)
    return pt + (e - b * d) / (1.0 - b * b) * t


def _telescope_frame(t: np.ndarray, z: np.ndarray, centre: np.ndarray) -> np.ndarray:
    """[x_T, y_T, z | C]: x_T = t made perpendicular to the line of sight z, y_T = z x x_T."""
    z = z / np.linalg.norm(z)
    x = t - (t @ z) * z
    x /= np.linalg.norm(x)
    T = np.eye(4)
    T[:3, 0], T[:3, 1], T[:3, 2], T[:3, 3] = x, np.cross(z, x), z, centre
    return T


class CameraMount(NamedTuple):
    """A camera pose relative to a frame: offset (3 values, m) and rotation (rotation vector, 3
    values, rad) in that frame's axes; None means zero. relative_to = "telescope": the telescope
    frame [x_T, y_T, z | C] (`rtsceres.instrument_errors`; offset = right, down, forward);
    "camera": the zoom-1 camera frame (for the other zoom levels: how the camera moves as it zooms)."""

    offset: Optional[Tuple[float, float, float]] = None
    rotation: Optional[Tuple[float, float, float]] = None
    relative_to: str = "telescope"


def zoom_tool(level: int) -> str:
    """The tool name of zoom `level` in models and model files: "cam@zoom1", "cam@zoom2", ..."""
    if isinstance(level, bool) or not isinstance(level, (int, np.integer)) or level < 1:
        raise ValueError(f"a zoom level is an integer >= 1, got {level!r}")
    return f"cam@zoom{int(level)}"


_ARCSEC_RAD = math.pi / 648_000.0

#: The classic errors of the "survey" preset (radians, metres; see `VirtualRTS.preset`), read-only.
SURVEY_ERRORS = types.MappingProxyType(dict(
    collimation=12.0 * _ARCSEC_RAD,
    tilt_axis=-21.0 * _ARCSEC_RAD,
    vertical_index=17.0 * _ARCSEC_RAD,
    vertical_axis_tilt=1.5 * _ARCSEC_RAD,
    vertical_axis_tilt_direction=math.radians(63.0),
    edm_constant=2.4e-3,
    eccentricity=(0.3e-3, -0.2e-3),
    axis_offset=0.1e-3,
    camera_offset=(0.3e-3, -0.3e-3, 0.0),
    camera_rotation=(25.0 * _ARCSEC_RAD, -80.0 * _ARCSEC_RAD, 40.0 * _ARCSEC_RAD),
))

# Zoom levels of the survey preset: principal-point shift (px), the camera mount's change from
# zoom 1 (rotation vector in arc seconds, forward shift of the projection centre in mm). A zoom
# lens moves its projection centre and wobbles its principal ray as it zooms; the values are
# plausible, not measured.
_SURVEY_ZOOM_TABLE = (
    ((0.0, 0.0), (0.0, 0.0, 0.0), 0.0),
    ((1.3, -0.8), (4.0, -6.0, 10.0), 1.1),
    ((2.1, -1.9), (9.0, -11.0, 18.0), 2.3),
    ((3.4, -2.2), (13.0, -19.0, 31.0), 3.4),
    ((4.0, -3.6), (20.0, -24.0, 40.0), 4.2),
    ((5.2, -4.1), (26.0, -33.0, 52.0), 5.0),
    ((6.5, -5.0), (31.0, -40.0, 66.0), 5.6),
)


def survey_zooms(levels: int = 7):
    """The zoom levels of the "survey" preset: [(CameraIntrinsics, CameraMount or None), ...].

    1280 x 960 px at every level; focal length 2600 px * 30^((k - 1) / 6) (1x to 30x over seven
    levels: 2600 px to 78000 px); the principal point and the camera pose relative to zoom 1's
    camera (`CameraMount` with relative_to="camera": the projection centre moves forward by up to
    5.6 mm, the principal ray turns by up to ~85") change with the zoom as in
    `_SURVEY_ZOOM_TABLE`. Zoom 1 is (the default camera, None): the instrument's own camera.
    """
    if isinstance(levels, bool) or not isinstance(levels, (int, np.integer)) or not 1 <= levels <= 7:
        raise ValueError(f"levels must be an integer 1 .. 7 (zoom levels of the survey preset), got {levels!r}")
    out = []
    for k in range(int(levels)):
        (du, dv), rot, forward = _SURVEY_ZOOM_TABLE[k]
        c = _default_camera()
        f = c.fu * 30.0 ** (k / 6.0)
        intr = CameraIntrinsics(fu=f, fv=f, cu=c.cu + du, cv=c.cv + dv, skew=0.0, width=c.width, height=c.height)
        if k == 0:
            out.append((intr, None))
        else:
            mount = CameraMount(offset=(0.0, 0.0, forward * 1e-3),
                                rotation=tuple(float(x) * _ARCSEC_RAD for x in rot), relative_to="camera")
            out.append((intr, mount))
    return out


def other_face(phi, theta):
    """The controls of the same line of sight in the other face: ((phi + pi) mod 2 pi,
    (2 pi - theta) mod 2 pi), Hz + 200 gon and V' = 400 gon - V (Sec. 5 "Faces"; the paper's
    phi - pi, -theta is the same modulo 2 pi). Exact for an ideal instrument; on a real one the
    line of sight differs by twice the collimation and index effects. Numpy broadcasting."""
    p, t = _broadcast(phi=_angles(phi, "phi"), theta=_angles(theta, "theta"))
    return _wrap(p + math.pi), _wrap(2.0 * math.pi - t)


def face_of(theta):
    """The face of zenith angles theta: 1 for theta in [0, pi) (mod 2 pi), 2 otherwise."""
    t = _wrap(_angles(theta, "theta"))
    return np.where(t < math.pi, 1, 2)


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
            if name == "angle" and value > _MAX_ANGLE_STD:
                raise ValueError(
                    f"GaussianNoise.angle = {value} rad is implausibly large (> {_MAX_ANGLE_STD} rad): arc seconds, "
                    "mgon or degrees passed as radians? convert with rtsceres.units.to_radians(x, 'arcsec')"
                )
            if name == "distance" and value > _MAX_LENGTH_NOISE:
                raise ValueError(
                    f"GaussianNoise.distance = {value} m is implausibly large (> {_MAX_LENGTH_NOISE} m): "
                    "millimetres passed as metres?"
                )
            object.__setattr__(self, name, value)
        if isinstance(self.seed, bool) or not isinstance(self.seed, (int, np.integer)) or self.seed < 0:
            raise ValueError(f"GaussianNoise.seed must be a non-negative integer, got {self.seed!r}")
        object.__setattr__(self, "seed", int(self.seed))

    @property
    def is_zero(self) -> bool:
        return self.angle == 0.0 and self.distance == 0.0 and self.pixel == 0.0


# A standard deviation of an angle above this (rad, 5.7 degrees) is not the noise of a surveying
# instrument but, almost surely, arc seconds, mgon or degrees passed as radians.
_MAX_ANGLE_STD = 0.1
# Lengths (m) above this are millimetres passed as metres (std, quantum, gross-error size).
_MAX_LENGTH_NOISE = 1.0


def _noise_number(value, name: str, *, limit: Optional[float] = None, hint: str = "") -> float:
    if isinstance(value, bool):
        raise ValueError(f"NoiseModel.{name} must be a number, got {value!r}")
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"NoiseModel.{name} must be a number, got {value!r}") from None
    if not math.isfinite(x) or x < 0.0:
        raise ValueError(f"NoiseModel.{name} must be finite and >= 0, got {x}")
    if limit is not None and x > limit:
        raise ValueError(f"NoiseModel.{name} = {x} is implausibly large (> {limit}){hint}")
    return x


def _one_of(name: str, values: Dict[str, Optional[float]], scale: Dict[str, float], **limits) -> float:
    given = {k: v for k, v in values.items() if v is not None}
    if len(given) > 1:
        raise ValueError(f"NoiseModel: pass only one of {', '.join(given)} (they are the same {name} in other units)")
    if not given:
        return 0.0
    key, value = next(iter(given.items()))
    x = _noise_number(value, key) * scale[key]
    if "limit" in limits and x > limits["limit"]:
        raise ValueError(
            f"NoiseModel.{key} = {value} is {x:.3g} in SI units, implausibly large (> {limits['limit']}): "
            f"{limits.get('hint', '')}"
        )
    return x


_ARCSEC = math.pi / 648_000.0
_MGON = math.pi / 200_000.0


class NoiseModel:
    """Measurement noise and data defects of a simulated instrument, from a seeded numpy Generator.

    Keyword-only; every quantity is stored in radians / metres / pixels, and the unit keywords
    convert explicitly (pass at most one spelling of each quantity):

    angle, angle_arcsec, angle_mgon:
        standard deviation of the encoder error added to phi and to theta (independently), one
        pair per pointing (as `GaussianNoise.angle`).
    distance, distance_mm; distance_ppm:
        EDM noise "a + b ppm": the standard deviation of the error added to an EDM distance d is
        a + b 1e-6 |d| (a = distance in m, b = distance_ppm).
    pixel:
        standard deviation (px) of the error added to u and to v of `backproject` and
        `image_points`.
    coordinate, coordinate_mm:
        isotropic Gaussian error (std per coordinate, m) added to every returned point (the noise
        model the least-squares refinement assumes; useful for statistical tests).
    quantum, quantum_mm:
        output quantisation of the API: returned coordinates (and `measure`'s slope distance)
        are rounded to multiples of quantum (e.g. 1e-4 m = 0.1 mm). 0: none.
    angle_quantum, angle_quantum_arcsec, angle_quantum_mgon:
        rounding of the angles `measure` reports (display resolution). 0: none.
    outlier_rate, outlier_size, outlier_size_mm:
        gross errors: each returned point is, with probability outlier_rate, displaced by
        outlier_size (m) in a uniformly random direction (`measure`: the slope distance by
        +-outlier_size).
    seed:
        seed of the numpy Generator; a driver reproduces its measurements exactly from it
        (`reset_noise`).

    Order inside one call: pointing error, distance / pixel error, the instrument's kinematics,
    coordinate error, gross errors, quantisation. A `GaussianNoise` is the special case
    ``NoiseModel(angle=g.angle, distance=g.distance, pixel=g.pixel, seed=g.seed)`` and draws the
    same random numbers (`NoiseModel.coerce`).
    """

    __slots__ = ("angle", "distance", "distance_ppm", "pixel", "coordinate", "quantum", "angle_quantum",
                 "outlier_rate", "outlier_size", "seed")

    def __init__(
        self,
        *,
        angle: Optional[float] = None,
        angle_arcsec: Optional[float] = None,
        angle_mgon: Optional[float] = None,
        distance: Optional[float] = None,
        distance_mm: Optional[float] = None,
        distance_ppm: float = 0.0,
        pixel: float = 0.0,
        coordinate: Optional[float] = None,
        coordinate_mm: Optional[float] = None,
        quantum: Optional[float] = None,
        quantum_mm: Optional[float] = None,
        angle_quantum: Optional[float] = None,
        angle_quantum_arcsec: Optional[float] = None,
        angle_quantum_mgon: Optional[float] = None,
        outlier_rate: float = 0.0,
        outlier_size: Optional[float] = None,
        outlier_size_mm: Optional[float] = None,
        seed: int = 0,
    ):
        angle_hint = "did you pass arc seconds, mgon or degrees as radians? use angle_arcsec= or angle_mgon="
        length_hint = "did you pass millimetres as metres? use the *_mm keyword"
        s = object.__setattr__
        s(self, "angle", _one_of("angle", dict(angle=angle, angle_arcsec=angle_arcsec, angle_mgon=angle_mgon),
                                 dict(angle=1.0, angle_arcsec=_ARCSEC, angle_mgon=_MGON),
                                 limit=_MAX_ANGLE_STD, hint=angle_hint))
        s(self, "distance", _one_of("distance", dict(distance=distance, distance_mm=distance_mm),
                                    dict(distance=1.0, distance_mm=1e-3), limit=_MAX_LENGTH_NOISE, hint=length_hint))
        s(self, "distance_ppm", _noise_number(distance_ppm, "distance_ppm", limit=1e4, hint=" (parts per million)"))
        s(self, "pixel", _noise_number(pixel, "pixel", limit=1e4, hint=" pixels"))
        s(self, "coordinate", _one_of("coordinate", dict(coordinate=coordinate, coordinate_mm=coordinate_mm),
                                      dict(coordinate=1.0, coordinate_mm=1e-3), limit=_MAX_LENGTH_NOISE,
                                      hint=length_hint))
        s(self, "quantum", _one_of("quantum", dict(quantum=quantum, quantum_mm=quantum_mm),
                                   dict(quantum=1.0, quantum_mm=1e-3), limit=_MAX_LENGTH_NOISE, hint=length_hint))
        s(self, "angle_quantum", _one_of(
            "angle_quantum",
            dict(angle_quantum=angle_quantum, angle_quantum_arcsec=angle_quantum_arcsec,
                 angle_quantum_mgon=angle_quantum_mgon),
            dict(angle_quantum=1.0, angle_quantum_arcsec=_ARCSEC, angle_quantum_mgon=_MGON),
            limit=_MAX_ANGLE_STD, hint=angle_hint))
        rate = _noise_number(outlier_rate, "outlier_rate")
        if rate > 1.0:
            raise ValueError(f"NoiseModel.outlier_rate is a probability in [0, 1], got {rate} (5 % is 0.05)")
        s(self, "outlier_rate", rate)
        s(self, "outlier_size", _one_of("outlier_size", dict(outlier_size=outlier_size, outlier_size_mm=outlier_size_mm),
                                        dict(outlier_size=1.0, outlier_size_mm=1e-3), limit=100.0,
                                        hint=length_hint))
        if rate > 0.0 and self.outlier_size == 0.0:
            raise ValueError("NoiseModel: outlier_rate > 0 needs the size of the gross errors, outlier_size (m) "
                             "or outlier_size_mm")
        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
            raise ValueError(f"NoiseModel.seed must be a non-negative integer, got {seed!r}")
        s(self, "seed", int(seed))

    def __setattr__(self, name, value):
        raise AttributeError("NoiseModel is immutable; use NoiseModel.replace(...)")

    def _values(self) -> tuple:
        return tuple(getattr(self, k) for k in self.__slots__)

    def __eq__(self, other) -> bool:
        return isinstance(other, NoiseModel) and self._values() == other._values()

    def __hash__(self) -> int:
        return hash(self._values())

    def __repr__(self) -> str:
        parts = []
        if self.angle:
            parts.append(f"angle={self.angle / _ARCSEC:.4g}\"")
        if self.distance or self.distance_ppm:
            parts.append(f"distance={self.distance * 1e3:.4g} mm + {self.distance_ppm:.4g} ppm")
        if self.pixel:
            parts.append(f"pixel={self.pixel:.4g} px")
        if self.coordinate:
            parts.append(f"coordinate={self.coordinate * 1e3:.4g} mm")
        if self.quantum:
            parts.append(f"quantum={self.quantum * 1e3:.4g} mm")
        if self.angle_quantum:
            parts.append(f"angle_quantum={self.angle_quantum / _ARCSEC:.4g}\"")
        if self.outlier_rate:
            parts.append(f"outliers={self.outlier_rate:.4g} x {self.outlier_size * 1e3:.4g} mm")
        parts.append(f"seed={self.seed}")
        return f"NoiseModel({', '.join(parts)})"

    def replace(self, **changes) -> "NoiseModel":
        """A copy with some quantities changed (SI keywords or the unit spellings)."""
        current = {k: getattr(self, k) for k in self.__slots__}
        groups = {
            "angle": ("angle_arcsec", "angle_mgon"), "distance": ("distance_mm",),
            "coordinate": ("coordinate_mm",), "quantum": ("quantum_mm",),
            "angle_quantum": ("angle_quantum_arcsec", "angle_quantum_mgon"), "outlier_size": ("outlier_size_mm",),
        }
        for key, spellings in groups.items():
            if any(s in changes for s in spellings):
                current.pop(key)
        current.update(changes)
        return NoiseModel(**current)

    @property
    def is_zero(self) -> bool:
        """True if the model changes nothing (no noise, no quantisation, no outliers)."""
        return all(getattr(self, k) == 0.0 for k in self.__slots__ if k != "seed")

    @classmethod
    def survey(cls, seed: int = 0) -> "NoiseModel":
        """The noise of a 1" total station (ISO 17123-3 class): angles 1" (0.31 mgon) per reading,
        EDM 1 mm + 1.5 ppm, target centring in the image 0.1 px, coordinates output at 0.1 mm,
        angles displayed at 0.1"; no gross errors."""
        return cls(angle_arcsec=1.0, distance_mm=1.0, distance_ppm=1.5, pixel=0.1, quantum_mm=0.1,
                   angle_quantum_arcsec=0.1, seed=seed)

    @classmethod
    def coerce(cls, noise) -> Optional["NoiseModel"]:
        """None, a NoiseModel, a GaussianNoise (converted, same random draws) or the name "survey"."""
        if noise is None or isinstance(noise, NoiseModel):
            return noise
        if isinstance(noise, GaussianNoise):
            return cls(angle=noise.angle, distance=noise.distance, pixel=noise.pixel, seed=noise.seed)
        if isinstance(noise, str):
            if noise == "survey":
                return cls.survey()
            raise ValueError(f"unknown noise preset {noise!r}; the only named noise is 'survey'")
        raise ValueError(
            f"noise must be a GaussianNoise, a NoiseModel, 'survey' or None, got {type(noise).__name__}"
        )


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
    if abs(x) > _MAX_ANGLE:
        raise ValueError(
            f"{name} = {x!r} rad is more than two turns (4 pi): degrees or gon passed as radians? convert with "
            "rtsceres.units.to_radians(value, 'deg')"
        )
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
        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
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

    def _output_noise(self, points: np.ndarray) -> np.ndarray:
        """Coordinate noise, gross errors and quantisation of returned points (..., 3)."""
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
        if nm.quantum > 0.0:
            points = np.round(points / nm.quantum) * nm.quantum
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
                hz = np.round(np.asarray(_wrap(hz)) / nm.angle_quantum) * nm.angle_quantum
                v = np.round(np.asarray(_wrap(v)) / nm.angle_quantum) * nm.angle_quantum
            if nm.quantum > 0.0:
                distance = np.round(distance / nm.quantum) * nm.quantum
        return hz, v, distance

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
        hz, v, distance = self._measurement_noise(phi, theta, distance)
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
        nm = self._noise_model
        if nm is not None and nm.pixel > 0.0:
            uv = uv + self._rng.normal(0.0, nm.pixel, size=uv.shape)
        return ImagePoints(tuple(n for n, ok in zip(names, visible) if ok), uv, distance)


# ---------------------------------------------------------------------------------------------
# the instrument
# ---------------------------------------------------------------------------------------------


class VirtualRTS(_InstrumentAPI):
    """A simulated robotic total station with the device API of Sec. 3.1.2 (see module docstring).

    Parameters (keyword-only; metres, radians)
    ----------
    The instrument is built in the order standing axis -> tilting axis -> instrument centre ->
    line of sight (EDM) -> camera. Each step is given either physically or by the classic
    instrument errors (definitions and signs: `rtsceres.instrument_errors`); within one step the two
    spellings exclude each other (ValueError), across steps they combine (e.g. a physical
    `vertical_axis` with a `tilt_axis` error). Everything not given is ideal.

    vertical_axis, vertical_axis_point:
        direction (normalised here; about +z) and a point of the standing axis (default: +z
        through the origin). Or, instead of the direction: ``vertical_axis_tilt`` (rad, >= 0, the
        compensator's residual tilt from the plumb line) towards the azimuth
        ``vertical_axis_tilt_direction`` (rad, clockwise from North).
    tilting_axis, tilting_axis_point:
        direction (normalised; about +x) and a point of the trunnion axis at phi = 0. Or
        ``tilt_axis`` (rad): the tilting-axis error i (East made perpendicular to the standing
        axis, its right end raised by i), and ``axis_offset`` (m): the trunnion axis passes
        axis_offset in front of the standing axis (the instrument centre is then
        vertical_axis_point + axis_offset n, n = a x t / |a x t|).
    edm_pose0:
        4x4 rigid pose of the EDM frame at phi = theta = 0. Or: ``collimation`` c (rad),
        ``vertical_index`` (rad), ``edm_constant`` (m, d_read - d_true), ``eccentricity``
        (2 values, m: right, down in the telescope frame). Only the EDM's origin and ray (z) are
        observable; its x axis is the camera x projected onto the plane normal to the ray (the
        paper's convention, eq. 79), whatever roll is given.
    cam_pose0:
        4x4 rigid pose of the camera frame at phi = theta = 0. Or ``camera_offset`` (3 values, m)
        and ``camera_rotation`` (rotation vector, 3 values, rad) relative to the telescope frame
        [x_T, y_T, z | C] (module docstring of `rtsceres.instrument_errors`). Default: the
        camera coaxial with the line of sight at the instrument centre (the identity for the
        ideal instrument).
    camera:
        `rtsceres.CameraIntrinsics` (default: 1280 x 960 px, f = 2600 px, centred).
    zooms:
        optional zoom levels [(intrinsics, pose), ...], zoom 1 first (the paper's device has
        seven; Sec. 5 "Optical Zoom Levels"). pose is a 4x4 camera pose at phi = theta = 0, a
        `CameraMount` (offset and rotation relative to the telescope frame) or None (the camera
        pose above). Zoom 1 is the "cam" tool; with zooms the camera tools "cam@zoom1" ...
        "cam@zoomK" also exist (`truth`, `pose`, ``backproject(..., zoom=k)``). Excludes `camera`
        (zoom 1's intrinsics are zooms[0][0]) and, if zooms[0] has a pose, cam_pose0 and the
        camera errors.
    noise:
        `GaussianNoise`, `NoiseModel`, "survey" (`NoiseModel.survey()`) or None (noise-free).
    name:
        a label for `repr` (presets set it).
    scene:
        a `rtsceres.scene.Scene` of targets for ``measure`` / ``image_points`` (default: empty).
    """

    def __init__(
        self,
        *,
        vertical_axis=None,
        vertical_axis_point=None,
        tilting_axis=None,
        tilting_axis_point=None,
        edm_pose0=None,
        cam_pose0=None,
        camera: Optional[CameraIntrinsics] = None,
        noise=None,
        name: str = "custom",
        scene: Optional[Scene] = None,
        collimation: Optional[float] = None,
        tilt_axis: Optional[float] = None,
        vertical_index: Optional[float] = None,
        vertical_axis_tilt: Optional[float] = None,
        vertical_axis_tilt_direction: Optional[float] = None,
        edm_constant: Optional[float] = None,
        eccentricity=None,
        axis_offset: Optional[float] = None,
        camera_offset=None,
        camera_rotation=None,
        zooms=None,
    ):
        def conflict(physical, errors):
            raise ValueError(
                f"pass either {physical} or {' / '.join(errors)}: both describe the same part of the instrument"
            )

        # 1. standing axis
        if vertical_axis is not None:
            if vertical_axis_tilt is not None or vertical_axis_tilt_direction is not None:
                conflict("vertical_axis", ["vertical_axis_tilt", "vertical_axis_tilt_direction"])
            self._a = _unit(vertical_axis, "vertical_axis")
        else:
            tau = _error_angle(vertical_axis_tilt, "vertical_axis_tilt")
            if tau < 0.0:
                raise ValueError(
                    f"vertical_axis_tilt is a magnitude >= 0 (rad), got {tau}; give the lean's azimuth in "
                    "vertical_axis_tilt_direction"
                )
            psi = _error_angle(vertical_axis_tilt_direction, "vertical_axis_tilt_direction", limit=_MAX_ANGLE)
            self._a = np.array([math.sin(tau) * math.sin(psi), math.sin(tau) * math.cos(psi), math.cos(tau)])
        self._pv = _vector((0.0, 0.0, 0.0) if vertical_axis_point is None else vertical_axis_point,
                           "vertical_axis_point")
        a = self._a
        # 2. tilting axis
        if tilting_axis is not None:
            if tilt_axis is not None:
                conflict("tilting_axis", ["tilt_axis"])
            self._t = _unit(tilting_axis, "tilting_axis")
        else:
            i = _error_angle(tilt_axis, "tilt_axis")
            self._t = math.cos(i) * _east_perpendicular(a) + math.sin(i) * a
        if np.linalg.norm(np.cross(self._a, self._t)) < _MIN_AXIS_SINE:
            raise ValueError(
                "tilting_axis is parallel to vertical_axis; an RTS needs two axes about 90 degrees apart"
            )
        t = self._t
        # 3. instrument centre on the tilting axis
        if tilting_axis_point is not None:
            if axis_offset is not None:
                conflict("tilting_axis_point", ["axis_offset"])
            self._pt = _vector(tilting_axis_point, "tilting_axis_point")
        else:
            n = np.cross(a, t)
            self._pt = self._pv + _error_length(axis_offset, "axis_offset") * n / np.linalg.norm(n)
        centre = _common_normal_foot(a, self._pv, t, self._pt)
        # 4. line of sight (EDM)
        edm_errors = dict(collimation=collimation, vertical_index=vertical_index, edm_constant=edm_constant,
                          eccentricity=eccentricity)
        if edm_pose0 is not None:
            if any(v is not None for v in edm_errors.values()):
                conflict("edm_pose0", [k for k, v in edm_errors.items() if v is not None])
            edm0 = _rigid(edm_pose0, "edm_pose0")
        else:
            c = _error_angle(collimation, "collimation")
            index = _error_angle(vertical_index, "vertical_index")
            k = _error_length(edm_constant, "edm_constant")
            ecc = _error_lengths(eccentricity, "eccentricity", 2)
            u = a - (a @ t) * t
            u /= np.linalg.norm(u)
            zi = math.cos(index) * u + math.sin(index) * np.cross(t, u)
            z = math.cos(c) * zi - math.sin(c) * t
            tel = _telescope_frame(t, z, centre)
            edm0 = tel.copy()
            edm0[:3, 3] = centre + ecc[0] * tel[:3, 0] + ecc[1] * tel[:3, 1] - k * z
        if np.linalg.norm(np.cross(edm0[:3, 2], t)) < _MIN_AXIS_SINE:
            raise ValueError("the EDM ray lies along the tilting axis; the telescope could not sight anything")
        self._telescope = _telescope_frame(t, edm0[:3, 2], centre)
        # 5. camera(s)
        mount_given = camera_offset is not None or camera_rotation is not None
        if cam_pose0 is not None:
            if mount_given:
                conflict("cam_pose0", ["camera_offset", "camera_rotation"])
            cam0 = _rigid(cam_pose0, "cam_pose0")
        else:
            cam0 = self._mount(CameraMount(camera_offset, camera_rotation))
        if zooms is not None:
            if camera is not None:
                raise ValueError("pass the intrinsics of zoom 1 as zooms[0], not also as camera")
            levels = self._zoom_levels(zooms, cam0, explicit=cam_pose0 is not None or mount_given)
            cam0 = levels[0][1]
        else:
            if camera is None:
                camera = _default_camera()
            if not isinstance(camera, CameraIntrinsics):
                raise ValueError(f"camera must be an rtsceres.CameraIntrinsics, got {type(camera).__name__}")
            levels = [(_copy_camera(camera), cam0)]
        self._cameras = [c for c, _ in levels]
        self._pose0 = {"edm": _edm_frame_from_camera(edm0, cam0), "cam": cam0}
        if zooms is not None:
            for level, (_, pose) in enumerate(levels, start=1):
                self._pose0[zoom_tool(level)] = pose
        self._zoom = 1
        self._set_noise(noise)
        self._name = str(name)
        self.reset_noise()
        self._init_instrument(scene)

    def _mount(self, mount: "CameraMount", camera0: Optional[np.ndarray] = None) -> np.ndarray:
        """The camera pose at phi = theta = 0 of a mount (relative to the telescope frame, or to
        the zoom-1 camera `camera0`)."""
        offset = _error_lengths(mount.offset, "camera_offset", 3)
        rotation = _error_lengths(mount.rotation, "camera_rotation", 3, angle=True)
        if mount.relative_to == "telescope":
            frame = self._telescope
        elif mount.relative_to == "camera" and camera0 is not None:
            frame = camera0
        elif mount.relative_to == "camera":
            raise ValueError("a CameraMount relative to the camera is only meaningful for the zoom levels 2 ..")
        else:
            raise ValueError(f"CameraMount.relative_to must be 'telescope' or 'camera', got {mount.relative_to!r}")
        return frame @ _pose(_rotation_vector(rotation), offset)

    def _zoom_levels(self, zooms, cam0: np.ndarray, explicit: bool):
        try:
            entries = list(zooms)
        except TypeError:
            raise ValueError("zooms must be a list of (CameraIntrinsics, pose) pairs, zoom 1 first") from None
        if not entries:
            raise ValueError("zooms is empty; pass at least one (CameraIntrinsics, pose) pair or None")
        if len(entries) > _MAX_ZOOMS:
            raise ValueError(f"zooms has {len(entries)} levels; at most {_MAX_ZOOMS} are supported")
        out = []
        for k, entry in enumerate(entries, start=1):
            if isinstance(entry, CameraIntrinsics):
                entry = (entry, None)
            try:
                intr, pose = entry
            except (TypeError, ValueError):
                raise ValueError(f"zooms[{k - 1}] must be a pair (CameraIntrinsics, pose or None), got {entry!r}") from None
            if not isinstance(intr, CameraIntrinsics):
                raise ValueError(f"zooms[{k - 1}][0] must be an rtsceres.CameraIntrinsics, got {type(intr).__name__}")
            if pose is None:
                T = cam0
            elif isinstance(pose, CameraMount):
                T = self._mount(pose, None if k == 1 else out[0][1])
            else:
                T = _rigid(pose, f"zooms[{k - 1}] pose")
            if k == 1 and pose is not None and explicit:
                raise ValueError("zoom 1's camera pose is given twice (zooms[0] and cam_pose0 / camera_offset / "
                                 "camera_rotation); give it once")
            out.append((_copy_camera(intr), T.copy()))
        return out

    # -- constructors ------------------------------------------------------------------------

    @classmethod
    def preset(cls, name: str, *, noise=None, scene: Optional[Scene] = None, zooms=None) -> "VirtualRTS":
        """A named instrument: one of `PRESETS`, noise-free unless `noise` is given, with one
        camera unless `zooms` is given: an integer k (1 .. 7) for the first k zoom levels of
        `survey_zooms` (the paper's device has seven; zoom 1 is the preset's own camera), or a list
        as for the constructor.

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
        "survey": a 1" total station with the classic errors at typical magnitudes (`SURVEY_ERRORS`,
            in the units of a calibration certificate): collimation 12", tilting-axis error -21",
            vertical index 17", a residual standing-axis tilt of 1.5" towards azimuth 63 deg, EDM
            constant +2.4 mm, line-of-sight eccentricity (0.3, -0.2) mm, tilting-axis offset 0.1 mm, a
            coaxial camera 0.3 mm right and 0.3 mm above the line of sight, rotated by
            (25", -80", 40") (rotation vector). With ``zooms=7`` the seven zoom levels of
            `survey_zooms` (f = 2600 px to 78000 px, each with its own principal point and camera
            mount). Noise: e.g. ``noise="survey"`` (`NoiseModel.survey`).
        """
        if zooms is not None and not isinstance(zooms, (list, tuple)):
            zooms = survey_zooms(zooms)
        if name == "ideal":
            drv = cls(name="ideal", noise=noise, scene=scene, zooms=zooms)
        elif name == "plt300":
            R = _rotation_vector([0.0, -0.4e-3, 0.0]) @ _rotation_vector([0.12e-3, 0.0, 0.0])
            drv = cls(cam_pose0=_pose(R, [-0.3e-3, -0.3e-3, 0.0]), name="plt300", noise=noise, scene=scene,
                      zooms=zooms)
        elif name == "survey":
            drv = cls(**SURVEY_ERRORS, name="survey", noise=noise, scene=scene, zooms=zooms)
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

    def with_noise(self, noise) -> "VirtualRTS":
        """A copy of this instrument with `noise` (`GaussianNoise`, `NoiseModel`, "survey" or None:
        noise-free), its generator freshly seeded (with a copy of the scene and the same pointing
        state and zoom)."""
        other = copy.copy(self)
        other._set_noise(noise)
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
        """The camera pose of zoom 1 at phi = theta = 0 (the "cam" tool)."""
        return self._pose0["cam"].copy()

    @property
    def telescope_pose0(self) -> np.ndarray:
        """The telescope frame [x_T, y_T, z | C] at phi = theta = 0 (`rtsceres.instrument_errors`)."""
        return self._telescope.copy()

    @property
    def tools(self) -> Tuple[str, ...]:
        """The tool names of `pose` and `truth`: "edm", "cam" and, with zoom levels, "cam@zoom1" ..."""
        return tuple(self._pose0)

    @property
    def camera(self) -> CameraIntrinsics:
        """The intrinsics the device API reports for the current zoom (a copy): K,
        principal_point, width, height."""
        return _copy_camera(self._cameras[self._zoom - 1])

    @property
    def zoom_levels(self) -> int:
        """Number of zoom levels (1 without `zooms`)."""
        return len(self._cameras)

    @property
    def zoom(self) -> int:
        """The current zoom level, 1 .. zoom_levels (settable, like a real instrument's API):
        `camera`, `backproject` and `image_points` use it."""
        return self._zoom

    @zoom.setter
    def zoom(self, level: int) -> None:
        self._zoom = self._check_zoom(level)

    def _check_zoom(self, level) -> int:
        if isinstance(level, bool) or not isinstance(level, (int, np.integer)):
            raise ValueError(f"zoom must be an integer level 1 .. {self.zoom_levels}, got {level!r}")
        if not 1 <= int(level) <= self.zoom_levels:
            raise ValueError(f"zoom level {level} does not exist; this instrument has levels 1 .. {self.zoom_levels}")
        return int(level)

    def zoom_camera(self, level: int) -> CameraIntrinsics:
        """The intrinsics of zoom `level` (a copy)."""
        return _copy_camera(self._cameras[self._check_zoom(level) - 1])

    def _camera_tool(self, level: int) -> str:
        return "cam" if level == 1 else zoom_tool(level)

    @property
    def instrument(self) -> "InstrumentErrors":
        """The classic instrument errors of this instrument (collimation, tilt_axis,
        vertical_index, vertical_axis_tilt, vertical_axis_tilt_direction, edm_constant,
        eccentricity, axis_offset, camera_offset, camera_rotation, ...; radians and metres),
        computed from its physical description with the definitions of `rtsceres.instrument_errors`.
        For an instrument built from these keywords they are the configured values (to round-off)."""
        return errors_from_geometry(self._a, self._pv, self._t, self._pt, self._pose0["edm"], self._pose0["cam"])

    @property
    def vertical_axis_tilt(self) -> float:
        """Angle (rad) between the standing axis and the reference +z (Up)."""
        return math.atan2(math.hypot(self._a[0], self._a[1]), self._a[2])

    @property
    def nonperpendicularity(self) -> float:
        """asin(t . a) (rad): the trunnion axis' deviation from perpendicular to the standing axis
        (the tilting-axis error ``instrument.tilt_axis``)."""
        return math.asin(max(-1.0, min(1.0, float(self._t @ self._a))))

    @property
    def axis_offset(self) -> float:
        """Length (m) of the common normal of the two axes (0 if they intersect); the signed value is
        ``instrument.axis_offset``."""
        n = np.cross(self._a, self._t)
        return abs(float((self._pt - self._pv) @ n)) / float(np.linalg.norm(n))

    # -- the instrument's kinematics (its own implementation) --------------------------------

    def pose(self, tool: str, phi, theta) -> np.ndarray:
        """True pose A(phi) B(theta) pose0 of a tool ("edm", "cam", or "cam@zoomk"), shape
        (..., 4, 4). Noise-free.

        Not part of the device API of Sec. 3.1.2 (a real instrument does not report it); for tests
        and visualisation.
        """
        if tool not in self._pose0:
            raise ValueError(f"unknown tool {tool!r}; the instrument has {', '.join(map(repr, self._pose0))}")
        phi, theta = _broadcast(phi=_angles(phi, "phi"), theta=_angles(theta, "theta"))
        return self._pose(tool, phi, theta)

    def _pose(self, tool: str, phi: np.ndarray, theta: np.ndarray) -> np.ndarray:
        A = _rotation_about_line(self._a, self._pv, -phi)
        B = _rotation_about_line(self._t, self._pt, -theta)
        return A @ B @ self._pose0[tool]

    def measure_edm(self, phi, theta, d) -> np.ndarray:
        """F_EDM (eq. 11): the point at distance d (m) along the EDM ray, in the reference frame.

        phi, theta, d broadcast like numpy; scalars give shape (3,), arrays (..., 3). With noise,
        the pointing and the distance are perturbed, then the returned point (coordinate noise,
        gross errors, quantisation; see `NoiseModel`).
        """
        phi_a, theta_a, d_a = _angles(phi, "phi"), _angles(theta, "theta"), _as_array(d, "d")
        _, _, d_b = _broadcast(phi=phi_a, theta=theta_a, d=d_a)  # validates, gives the full shape
        phi_n, theta_n = self._pointing_noise(phi_a, theta_a)  # one error pair per pointing
        phi_b, theta_b = np.broadcast_to(phi_n, d_b.shape), np.broadcast_to(theta_n, d_b.shape)
        d_b = self._distance_noise(d_b)
        T = self._pose("edm", phi_b, theta_b)
        return self._output_noise(T[..., :3, 3] + d_b[..., None] * T[..., :3, 2])

    def backproject(self, phi, theta, u, v, d, zoom: Optional[int] = None) -> np.ndarray:
        """F_CAM (eq. 12, 96): the point at ray length d (m) from the camera centre on the view ray
        of pixel (u, v), in the reference frame, for the camera of zoom level `zoom` (default: the
        current `zoom`).

        The camera-frame direction is K^-1 [u, v, 1] normalised. All arguments broadcast; scalars
        give shape (3,), arrays (..., 3). With noise, the pointing and the pixel are perturbed,
        then the returned point.
        """
        level = self._zoom if zoom is None else self._check_zoom(zoom)
        args = {k: _as_array(x, k) for k, x in dict(phi=phi, theta=theta, u=u, v=v, d=d).items()}
        _angles(args["phi"], "phi"), _angles(args["theta"], "theta")
        _, _, u_b, v_b, d_b = _broadcast(**args)
        phi_n, theta_n = self._pointing_noise(args["phi"], args["theta"])  # one error pair per pointing
        phi_b, theta_b = np.broadcast_to(phi_n, d_b.shape), np.broadcast_to(theta_n, d_b.shape)
        u_b, v_b = self._pixel_noise(u_b, v_b)
        c = self._cameras[level - 1]
        # K^-1 [u v 1]: K is upper triangular, so y first, then x.
        y = (v_b - c.cv) / c.fv
        x = (u_b - c.cu - c.skew * y) / c.fu
        ray = np.stack([x, y, np.ones_like(x)], axis=-1)
        ray /= np.linalg.norm(ray, axis=-1, keepdims=True)
        T = self._pose(self._camera_tool(level), phi_b, theta_b)
        return self._output_noise(T[..., :3, 3] + d_b[..., None] * np.einsum("...ij,...j->...i", T[..., :3, :3], ray))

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
        T = self._pose(self._camera_tool(self._zoom), np.asarray(phi, dtype=float), np.asarray(theta, dtype=float))
        l = (points - T[:3, 3]) @ T[:3, :3]
        distance = np.linalg.norm(l, axis=-1)
        front = l[:, 2] > 0.0
        c = self._cameras[self._zoom - 1]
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
        cameras {"cam": intrinsics}; with zoom levels also the tools and cameras "cam@zoom1" ..
        "cam@zoomK" (zoom 1 = "cam")."""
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
        cameras = {"cam": _copy_camera(self._cameras[0])}
        if len(self._pose0) > 2:
            cameras.update({zoom_tool(k): _copy_camera(c) for k, c in enumerate(self._cameras, start=1)})
        return KinematicModel(base=base, joints=[j1, j2], tools=tools, cameras=cameras)

    # -- misc ----------------------------------------------------------------------------------

    def __copy__(self) -> "VirtualRTS":
        # an independent instrument: own arrays, own camera, and a copy of the noise generator's
        # state (both continue with the same sequence but do not disturb each other)
        other = VirtualRTS.__new__(VirtualRTS)
        other.__dict__.update(self.__dict__)
        other._pose0 = {k: v.copy() for k, v in self._pose0.items()}
        other._cameras = [_copy_camera(c) for c in self._cameras]
        other._telescope = self._telescope.copy()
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
        c = self._cameras[0]
        zooms = f", zoom levels={len(self._cameras)} (current {self._zoom})" if len(self._cameras) > 1 else ""
        return (
            f"VirtualRTS({self._name}: vertical_axis_tilt={g(self.vertical_axis_tilt)} rad, "
            f"nonperpendicularity={g(self.nonperpendicularity)} rad, axis_offset={g(self.axis_offset)} m, "
            f"{', '.join(tools)}, camera={c.width}x{c.height} px f=({g(c.fu)}, {g(c.fv)}) "
            f"c=({g(c.cu)}, {g(c.cv)}) skew={g(c.skew)}{zooms}, noise={self._noise!r})"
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
    intrinsics for ``backproject`` / ``image_points`` / ``camera``; "cam@zoom3" selects a zoom
    level of a model with zoom tools); noise: `GaussianNoise`, `NoiseModel`, "survey" or None, with
    the same meaning as for `VirtualRTS`; scene: `Scene` (default empty).
    """

    def __init__(
        self,
        model: KinematicModel,
        *,
        scene: Optional[Scene] = None,
        noise=None,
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
        self._model = model.copy()
        self._edm, self._cam = str(edm_tool), str(cam_tool)
        self._set_noise(noise)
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

    def with_noise(self, noise) -> "ModelRTS":
        """A copy of this simulator with `noise`, its generator freshly seeded (and a copy of the scene)."""
        other = ModelRTS(self._model, scene=self._scene.copy(), noise=noise, edm_tool=self._edm,
                         cam_tool=self._cam, name=self._name)
        other._phi, other._theta, other._face = self._phi, self._theta, self._face
        return other

    def measure_edm(self, phi, theta, d) -> np.ndarray:
        """F_EDM (eq. 11) of the model, with noise like `VirtualRTS.measure_edm`."""
        phi_a, theta_a, d_a = _angles(phi, "phi"), _angles(theta, "theta"), _as_array(d, "d")
        _, _, d_b = _broadcast(phi=phi_a, theta=theta_a, d=d_a)
        phi_n, theta_n = self._pointing_noise(phi_a, theta_a)
        phi_b, theta_b = np.broadcast_to(phi_n, d_b.shape), np.broadcast_to(theta_n, d_b.shape)
        d_b = self._distance_noise(d_b)
        return self._output_noise(self._model.edm_point(phi_b, theta_b, d_b, tool=self._edm))

    def backproject(self, phi, theta, u, v, d, zoom: Optional[int] = None) -> np.ndarray:
        """F_CAM (eq. 12, 96) of the model, with noise like `VirtualRTS.backproject`. zoom=k uses the
        model's tool "cam@zoomk" (zoom 1 of a model without zoom tools: "cam") instead of cam_tool."""
        tool = self._cam if zoom is None else self._zoom_tool(zoom)
        args = {k: _as_array(x, k) for k, x in dict(phi=phi, theta=theta, u=u, v=v, d=d).items()}
        _angles(args["phi"], "phi"), _angles(args["theta"], "theta")
        _, _, u_b, v_b, d_b = _broadcast(**args)
        phi_n, theta_n = self._pointing_noise(args["phi"], args["theta"])
        phi_b, theta_b = np.broadcast_to(phi_n, d_b.shape), np.broadcast_to(theta_n, d_b.shape)
        u_b, v_b = self._pixel_noise(u_b, v_b)
        return self._output_noise(self._model.backproject(phi_b, theta_b, u_b, v_b, d_b, tool=tool))

    def _zoom_tool(self, zoom) -> str:
        if isinstance(zoom, bool) or not isinstance(zoom, (int, np.integer)) or zoom < 1:
            raise ValueError(f"zoom must be an integer level >= 1, got {zoom!r}")
        name = zoom_tool(int(zoom))
        if name in self._model.tools:
            return name
        if zoom == 1:
            return self._cam
        raise ValueError(f"the model has no tool {name!r} for zoom level {zoom}; it has {', '.join(self._model.tools)}")

    def zoom_camera(self, level: int) -> CameraIntrinsics:
        """The intrinsics of zoom `level` (tool "cam@zoomk", or cam_tool for level 1 without zoom tools)."""
        tool = self._zoom_tool(level)
        if tool not in self._model.cameras:
            raise ValueError(f"the model has no camera intrinsics for tool {tool!r}")
        return _copy_camera(self._model.cameras[tool])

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
