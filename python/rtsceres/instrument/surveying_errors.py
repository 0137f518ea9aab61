"""The classic instrument errors of a total station, read from a kinematic model (what a surveyor reads).

`instrument_errors(model)` turns any two-joint `rtsceres.KinematicModel` (the driver's truth, an
extracted or optimised model) into the errors a surveyor calibrates: collimation, tilting-axis
error, vertical index error, the standing-axis tilt, the EDM additive constant and the
line-of-sight eccentricity, the tilting-axis offset, and the camera's offset and rotation relative
to the telescope. `VirtualRTS(collimation=..., ...)` builds an instrument from the same quantities
and `VirtualRTS.instrument` reports them with the same definitions, so that
``instrument_errors(extract(record(driver)))`` reads back what was configured.
`format_instrument_errors` prints them in arc seconds and mgon (and mm) for reports and the CLI.

Everything is computed from the instrument's geometry at the controls phi = theta = 0, in the
reference frame (x East, y North, z Up; README "Conventions"), and is therefore independent of how
the model is parametrised (the DH gauge, the EDM frame's roll about its ray):

* a, the standing (vertical) axis, pointing up. The model turns by +phi about its joint-1 axis
  z_1 and phi runs clockwise seen from above, so a = -z_1 (z_1 = the base frame's z).
* t, the tilting (trunnion) axis at phi = 0, oriented to the right of the observer looking
  through the telescope in face I (V in [0, pi)): t = -z_2 with z_2 the z axis of DH frame 2 at
  phi = 0 (the telescope turns by +theta about z_2). For the ideal instrument t = East.
* z, the line of sight: the EDM ray (the z axis of the EDM tool); o its origin, where the EDM
  distance is zero.
* C, the instrument centre: the foot, on the tilting axis, of the common normal of the two axes
  (their intersection if they intersect). n = a x t / |a x t| is the direction of the common
  normal (the line of sight's direction in face I with the telescope horizontal).
* The telescope frame T = [x_T, y_T, z | C]: z = the line of sight, x_T = t made perpendicular to
  z (right), y_T = z x x_T (down when the telescope is horizontal in face I, like the image v
  axis). The ideal instrument's telescope frame at phi = theta = 0 is the identity.

Definitions and sign conventions (all angles in radians, lengths in metres)
---------------------------------------------------------------------------
Readings = truth + error, as in the instrument manuals' two-face formulas (face I: V in [0, pi);
face II: Hz + pi, V_II = 2 pi - V_I):

``collimation`` c (line-of-sight error)
    c = atan2(-z.t, |z - (z.t) t|): the angle of the line of sight from the plane perpendicular to
    the tilting axis, c > 0 when it points to the LEFT of the perpendicular in face I (towards -t).
    Then the face-I Hz reading is too large: Hz_I = Hz + c / sin V + i cot V (first order), and
    c = (Hz_I - Hz_II +- pi) / 2 at V = pi/2, the manufacturers' formula.
``tilt_axis`` i (tilting-axis error)
    i = atan2(t.a, |t - (t.a) a|) = asin(t.a): i > 0 when the right end of the tilting axis (in
    face I) is higher than the plane perpendicular to the standing axis. Its Hz effect in face I is
    + i cot V (zero at the horizon, growing towards the zenith); two-face:
    (Hz_I - Hz_II +- pi) / 2 = c / sin V + i cot V.
``vertical_index`` (V index error)
    The angle, about t, from the "up" direction perpendicular to the tilting axis,
    u = (a - (a.t) t) / |.|, to the line of sight's projection z_p = (z - (z.t) t) / |.| at
    theta = 0: vertical_index = atan2(z_p . (t x u), z_p . u). With it the V reading exceeds the
    zenith angle (relative to the standing axis) by vertical_index: V_read = V + vertical_index in
    face I, V_II = 2 pi - V + vertical_index, so vertical_index = (V_I + V_II - 2 pi) / 2.
``vertical_axis_tilt``, ``vertical_axis_tilt_direction`` (the compensator's residual)
    The angle between a and the reference Up (the plumb line), and the azimuth (clockwise from
    North, [0, 2 pi)) towards which the top of the standing axis leans:
    a = (sin tau sin psi, sin tau cos psi, cos tau). Not removed by two-face measurement: a target
    at azimuth Az reads V_read ~ V - tau cos(Az - psi) + vertical_index and
    Hz_read ~ Az + tau sin(Az - psi) cot V in both faces (first order).
``edm_constant`` k (EDM additive constant, as an error)
    The distance reading exceeds the distance from the foot f of the instrument centre on the line
    of sight by k: d_read = d_true + k, i.e. k = (C - o).z (o lies k behind f). The additive
    correction a surveyor applies is -k.
``eccentricity`` (line-of-sight eccentricity), 2 values
    The offset of the line of sight from the instrument centre, f - C with f = o + k z (the foot of
    C on the ray), in the telescope frame: (x_T component, y_T component) = (to the right, down).
    For a target at distance D: (Hz_I - Hz_II +- pi) / 2 gains -e_x / (D sin V) and V_I reads
    -e_y / D too small (first order); both vanish at long range.
``axis_offset`` (tilting-axis eccentricity)
    The signed length of the common normal: (C - q_1).n with q_1 its foot on the standing axis;
    > 0 when the tilting axis lies in front of the standing axis (towards the objective in face I).
``camera_offset``, 3 values; ``camera_rotation``, 3 values
    The camera centre relative to the telescope frame, T^-1 o_cam (metres: right, down, forward),
    and the rotation R_T^T R_cam of the camera frame relative to it as a rotation vector (axis
    times angle, radians, telescope-frame components: about x_T tilts the principal ray down in
    the image, about y_T to the right, about z it rolls the image).
``camera_collimation``, ``camera_vertical_index``
    c and the index error of the camera's principal ray instead of the EDM ray (what two-face
    camera observations of a target show).
``hz_encoder``, ``v_encoder``: ((harmonic, amplitude, phase), ...)
    The encoder errors of the Hz and V readings (rad): reading = psi + sum A sin(h psi + p), psi
    the true angle (`rtsceres.EncoderError`; the geometric errors above are those at psi = 0).
``edm_scale_ppm``, ``edm_cyclic`` = (amplitude, wavelength, phase)
    The EDM's scale (ppm) and cyclic error (m, m, rad): reading = d0 + scale 1e-6 d0 +
    A sin(2 pi d0 / wavelength + p), d0 the reading without them (`rtsceres.EdmError`).

Formulas are exact (no small-angle approximations); on the truth of a `VirtualRTS` built from
these keywords they read back the configured values to round-off (~1e-16 rad).
"""

from __future__ import annotations

import dataclasses
import math
from typing import Optional, Tuple

import numpy as np

from rtsceres import _core

from rtsceres.common.units import from_radians

__all__ = [
    "InstrumentErrors",
    "instrument_errors",
    "errors_from_geometry",
    "format_instrument_errors",
    "TILT_DIRECTION_MIN_ARCSEC",
    "ANGLE_FIELDS",
    "LENGTH_FIELDS",
    "ENCODER_FIELDS",
    "reading_errors",
]

#: Fields in radians (scalars).
ANGLE_FIELDS = (
    "collimation",
    "tilt_axis",
    "vertical_index",
    "vertical_axis_tilt",
    "vertical_axis_tilt_direction",
    "camera_collimation",
    "camera_vertical_index",
)
#: Fields in metres (scalars, then vectors).
LENGTH_FIELDS = ("edm_constant", "axis_offset", "eccentricity", "camera_offset")
#: Encoder errors: ((harmonic, amplitude (rad), phase (rad)), ...).
ENCODER_FIELDS = ("hz_encoder", "v_encoder")


def _encoder_coefficients(terms) -> dict:
    """{h: (A sin p, A cos p)}: the cos and sin coefficients of A sin(h psi + p)."""
    return {h: np.array([a * math.sin(p), a * math.cos(p)]) for h, a, p in terms}


def _cyclic_coefficients(cyclic) -> np.ndarray:
    a, _, p = cyclic
    return np.array([a * math.sin(p), a * math.cos(p)])


def reading_errors(model) -> dict:
    """The encoder and EDM reading errors of a KinematicModel in the fields of InstrumentErrors:
    amplitude and phase of each harmonic (A sin(h psi + p) = c cos(h psi) + s sin(h psi) with
    A = hypot(c, s), p = atan2(c, s))."""
    def terms(encoder):
        return tuple((h.harmonic, math.hypot(h.cos_coefficient, h.sin_coefficient),
                      math.atan2(h.cos_coefficient, h.sin_coefficient)) for h in encoder.harmonics)

    encoders = model.encoders
    e = model.edm
    return dict(hz_encoder=terms(encoders[0]) if encoders else (), v_encoder=terms(encoders[1]) if encoders else (),
                edm_scale_ppm=e.scale_ppm,
                edm_cyclic=(math.hypot(e.cyclic_cos, e.cyclic_sin), e.cyclic_wavelength,
                            math.atan2(e.cyclic_cos, e.cyclic_sin)))

# Below this sine of the angle between the two axes the common normal (and with it the
# instrument centre) is undefined; a total station has its axes ~90 degrees apart.
_MIN_AXIS_SINE = 1e-6
# The line of sight must not lie along the tilting axis (|z . t| = 1): then neither its
# collimation nor the telescope frame is defined.
_MIN_LOS_SINE = 1e-6


@dataclasses.dataclass(frozen=True)
class InstrumentErrors:
    """The classic instrument errors (radians, metres); definitions in the module docstring."""

    collimation: float = 0.0
    tilt_axis: float = 0.0
    vertical_index: float = 0.0
    vertical_axis_tilt: float = 0.0
    vertical_axis_tilt_direction: float = 0.0
    edm_constant: float = 0.0
    eccentricity: Tuple[float, float] = (0.0, 0.0)
    axis_offset: float = 0.0
    camera_offset: Tuple[float, float, float] = (0.0, 0.0, 0.0)
    camera_rotation: Tuple[float, float, float] = (0.0, 0.0, 0.0)
    camera_collimation: float = 0.0
    camera_vertical_index: float = 0.0
    hz_encoder: Tuple[Tuple[int, float, float], ...] = ()
    v_encoder: Tuple[Tuple[int, float, float], ...] = ()
    edm_scale_ppm: float = 0.0
    edm_cyclic: Tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __post_init__(self):
        sizes = {"eccentricity": 2, "camera_offset": 3, "camera_rotation": 3, "edm_cyclic": 3}
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if f.name in ENCODER_FIELDS:
                try:
                    terms = tuple((int(h), float(a), float(p)) for h, a, p in value)
                except (TypeError, ValueError):
                    raise ValueError(f"InstrumentErrors.{f.name} must be (harmonic, amplitude, phase) triples, got "
                                     f"{value!r}") from None
                if not all(math.isfinite(a) and math.isfinite(p) and h >= 1 for h, a, p in terms):
                    raise ValueError(f"InstrumentErrors.{f.name}: harmonics >= 1 with finite amplitude and phase")
                object.__setattr__(self, f.name, terms)
                continue
            if f.name in sizes:
                try:
                    v = tuple(float(x) for x in np.asarray(value, dtype=float).reshape(-1))
                except (TypeError, ValueError):
                    raise ValueError(f"InstrumentErrors.{f.name} must be {sizes[f.name]} numbers, got {value!r}") from None
                if len(v) != sizes[f.name]:
                    raise ValueError(f"InstrumentErrors.{f.name} must be {sizes[f.name]} numbers, got {len(v)}")
            else:
                try:
                    v = float(value)
                except (TypeError, ValueError):
                    raise ValueError(f"InstrumentErrors.{f.name} must be a number, got {value!r}") from None
            if not np.all(np.isfinite(v)):
                raise ValueError(f"InstrumentErrors.{f.name} is NaN or Inf")
            object.__setattr__(self, f.name, v)

    def as_dict(self) -> dict:
        """{field: value} (tuples for the vectors)."""
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}

    def difference(self, other: "InstrumentErrors") -> dict:
        """{field: self - other} as numpy values (the tilt direction wrapped to (-pi, pi])."""
        out = {}
        for name, value in self.as_dict().items():
            if name in ENCODER_FIELDS:
                # per harmonic of either: the amplitude of the difference of the two sine waves
                a, b = _encoder_coefficients(value), _encoder_coefficients(getattr(other, name))
                out[name] = {h: float(np.hypot(*(a.get(h, (0.0, 0.0)) - np.asarray(b.get(h, (0.0, 0.0))))))
                             for h in sorted(set(a) | set(b))}
                continue
            if name == "edm_cyclic":
                a, b = _cyclic_coefficients(value), _cyclic_coefficients(getattr(other, name))
                out[name] = np.asarray(float(np.hypot(*(a - b))))
                continue
            d = np.asarray(value, dtype=float) - np.asarray(getattr(other, name), dtype=float)
            if name == "vertical_axis_tilt_direction":
                d = np.asarray(math.remainder(float(d), 2.0 * math.pi))
            out[name] = d
        return out

    def __str__(self) -> str:
        return format_instrument_errors(self)


# ---------------------------------------------------------------------------------------------
# geometry
# ---------------------------------------------------------------------------------------------


def _unit(v: np.ndarray, what: str) -> np.ndarray:
    n = float(np.linalg.norm(v))
    if not (n > 0.0 and math.isfinite(n)):
        raise ValueError(f"{what} is undefined (zero or non-finite vector)")
    return v / n


def _vec(value, name: str) -> np.ndarray:
    v = np.asarray(value, dtype=float).reshape(-1)
    if v.shape != (3,) or not np.all(np.isfinite(v)):
        raise ValueError(f"{name} must be a finite 3-vector, got {value!r}")
    return v


def _pose(value, name: str) -> np.ndarray:
    T = np.asarray(value, dtype=float)
    if T.shape != (4, 4) or not np.all(np.isfinite(T)):
        raise ValueError(f"{name} must be a finite 4x4 pose")
    R = T[:3, :3]
    if np.max(np.abs(R.T @ R - np.eye(3))) > 1e-9 or np.linalg.det(R) < 0:
        raise ValueError(f"{name} must be a rigid pose [R t; 0 0 0 1]")
    return T


def _angle_from_plane(v: np.ndarray, normal: np.ndarray) -> float:
    """Signed angle of unit v from the plane perpendicular to unit `normal`: asin(v . normal),
    computed as atan2 for accuracy near 0 and pi/2."""
    p = float(v @ normal)
    return math.atan2(p, float(np.linalg.norm(v - p * normal)))


def errors_from_geometry(
    vertical_axis,
    vertical_axis_point,
    tilting_axis,
    tilting_axis_point,
    edm_pose,
    cam_pose=None,
) -> InstrumentErrors:
    """The instrument errors of an instrument given by its geometry at phi = theta = 0.

    vertical_axis: a, the standing axis' direction (normalised here; pointing up);
    vertical_axis_point: any point of it; tilting_axis: t (normalised; the face-I right end);
    tilting_axis_point: any point of it; edm_pose: 4x4 EDM pose (only its origin and z are used);
    cam_pose: 4x4 camera pose or None (camera fields 0). Definitions: module docstring.
    """
    a = _unit(_vec(vertical_axis, "vertical_axis"), "vertical_axis")
    pa = _vec(vertical_axis_point, "vertical_axis_point")
    t = _unit(_vec(tilting_axis, "tilting_axis"), "tilting_axis")
    pt = _vec(tilting_axis_point, "tilting_axis_point")
    E = _pose(edm_pose, "edm_pose")

    # standing axis tilt and its direction (azimuth of the lean, clockwise from North)
    horizontal = math.hypot(a[0], a[1])
    tau = math.atan2(horizontal, a[2])
    psi = math.atan2(a[0], a[1]) % (2.0 * math.pi) if horizontal > 0.0 else 0.0

    # tilting-axis error and the common normal of the axes
    tilt_axis = _angle_from_plane(t, a)
    cross = np.cross(a, t)
    if float(np.linalg.norm(cross)) < _MIN_AXIS_SINE:
        raise ValueError("the tilting axis is parallel to the standing axis: not a total station")
    n = cross / np.linalg.norm(cross)
    # feet of the common normal q1 (standing axis) and C (tilting axis), eq. 33-42
    feet = _core.line_constellation(q0=pa, d0=a, q1=pt, d1=t)
    q1, C = feet.closest_on_first, feet.closest_on_second
    axis_offset = float((C - q1) @ n)

    # line of sight: collimation and vertical index
    z = _unit(E[:3, 2], "the EDM ray")
    o = E[:3, 3]
    if float(np.linalg.norm(np.cross(z, t))) < _MIN_LOS_SINE:
        raise ValueError("the line of sight lies along the tilting axis; collimation is undefined")
    collimation, vertical_index, x_T = _collimation_and_index(z, a, t)
    y_T = np.cross(z, x_T)
    RT = np.column_stack([x_T, y_T, z])

    # EDM constant and eccentricity
    k = float((C - o) @ z)
    f = o + k * z
    ecc = (float((f - C) @ x_T), float((f - C) @ y_T))

    cam_offset, cam_rotation, cam_c, cam_index = (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), 0.0, 0.0
    if cam_pose is not None:
        K = _pose(cam_pose, "cam_pose")
        cam_offset = tuple(float(x) for x in RT.T @ (K[:3, 3] - C))
        cam_rotation = tuple(float(x) for x in _core.so3_log(RT.T @ K[:3, :3]))
        zc = _unit(K[:3, 2], "the camera's principal ray")
        if float(np.linalg.norm(np.cross(zc, t))) >= _MIN_LOS_SINE:
            cam_c, cam_index, _ = _collimation_and_index(zc, a, t)
    return InstrumentErrors(
        collimation=collimation,
        tilt_axis=tilt_axis,
        vertical_index=vertical_index,
        vertical_axis_tilt=tau,
        vertical_axis_tilt_direction=psi,
        edm_constant=k,
        eccentricity=ecc,
        axis_offset=axis_offset,
        camera_offset=cam_offset,
        camera_rotation=cam_rotation,
        camera_collimation=cam_c,
        camera_vertical_index=cam_index,
    )


def _collimation_and_index(z: np.ndarray, a: np.ndarray, t: np.ndarray):
    """(c, vertical index, x_T) of the ray z (unit) for the axes a, t (unit)."""
    c = -_angle_from_plane(z, t)
    u = _unit(a - (a @ t) * t, "the up direction perpendicular to the tilting axis")
    wv = np.cross(t, u)
    zp = z - (z @ t) * t
    index = math.atan2(float(zp @ wv), float(zp @ u))
    x_T = _unit(t - (t @ z) * z, "the telescope x axis")
    return c, index, x_T


def instrument_errors(model, *, edm_tool: str = "edm", cam_tool: Optional[str] = "cam") -> InstrumentErrors:
    """The classic instrument errors of a two-joint `KinematicModel` (module docstring).

    edm_tool: the tool whose z axis is the line of sight; cam_tool: the camera tool (or None, or a
    name the model lacks: camera fields 0), e.g. "cam@zoom3" for another zoom level. The same
    attribute names as `VirtualRTS.instrument`.
    """
    from rtsceres._core import KinematicModel

    if not isinstance(model, KinematicModel):
        hint = ""
        if hasattr(model, "instrument"):
            hint = " (for a VirtualRTS use driver.instrument, or instrument_errors(driver.truth))"
        elif hasattr(model, "model"):
            hint = " (for a ModelRTS pass its .model)"
        raise ValueError(f"instrument_errors needs an rtsceres.KinematicModel, got {type(model).__name__}{hint}")
    if model.dof != 2:
        raise ValueError(f"a total station model has 2 joints (phi, theta); this one has {model.dof}")
    tools = model.tools
    if edm_tool not in tools:
        raise ValueError(f"the model has no tool {edm_tool!r} (the line of sight); it has {', '.join(tools) or 'none'}")
    if cam_tool is not None and cam_tool not in tools:
        if cam_tool != "cam":
            raise ValueError(f"the model has no tool {cam_tool!r}; it has {', '.join(tools)}")
        cam_tool = None
    base = np.asarray(model.base, dtype=float)
    frame2 = base @ np.asarray(model.joints[0].link(0.0), dtype=float)
    zero = model.control_readings(0.0, 0.0)  # the readings at true angles 0 (encoder errors)
    edm = np.asarray(model.tool_pose(edm_tool, *zero), dtype=float)
    cam = None if cam_tool is None else np.asarray(model.tool_pose(cam_tool, *zero), dtype=float)
    errors = errors_from_geometry(-base[:3, 2], base[:3, 3], -frame2[:3, 2], frame2[:3, 3], edm, cam)
    return dataclasses.replace(errors, **reading_errors(model))


# ---------------------------------------------------------------------------------------------
# report
# ---------------------------------------------------------------------------------------------

_LABELS = {
    "collimation": "collimation error c",
    "tilt_axis": "tilting-axis error i",
    "vertical_index": "vertical index error",
    "vertical_axis_tilt": "vertical-axis tilt",
    "vertical_axis_tilt_direction": "vertical-axis tilt direction (azimuth)",
    "edm_constant": "EDM additive constant (d_read - d_true)",
    "eccentricity": "line-of-sight eccentricity (right, down)",
    "axis_offset": "tilting-axis offset",
    "camera_offset": "camera offset (right, down, forward)",
    "camera_rotation": "camera rotation vector (x, y, z)",
    "camera_collimation": "camera collimation",
    "camera_vertical_index": "camera vertical index",
    "edm_scale_ppm": "EDM scale error",
    "edm_cyclic": "EDM cyclic error (amplitude, wavelength, phase)",
}
_ENCODER_LABELS = {"hz_encoder": "Hz encoder", "v_encoder": "V encoder"}


def _fmt(values, scale: float, digits: int) -> str:
    vals = np.atleast_1d(np.asarray(values, dtype=float)) * scale
    return ", ".join(f"{v:+.{digits}f}" for v in vals)


#: The tilt direction is printed as "n/a" for a standing-axis tilt below this (arc seconds): half
#: the last digit the table prints the tilt with (0.001"), so exactly where the tilt itself reads
#: 0.000". The direction of a tilt that small is the direction of round-off or noise (a noise-free
#: extraction of an untilted instrument leaves ~1e-16 rad pointing anywhere); 0.0005" moves the
#: top of the axis by 2.4 nm per metre, far below what compensators (0.1"-0.5") resolve.
TILT_DIRECTION_MIN_ARCSEC = 0.0005


def format_instrument_errors(errors: InstrumentErrors, *, title: str = "", reference: Optional[InstrumentErrors] = None,
                             sigmas: Optional[InstrumentErrors] = None) -> str:
    """A Markdown table of the errors: angles in arc seconds and mgon, lengths in mm (the tilt
    direction in degrees; "n/a" for a tilt below `TILT_DIRECTION_MIN_ARCSEC`). With `reference`
    (e.g. the driver's configured values) a column of differences is added; with `sigmas` (their
    standard deviations, e.g. `rtsceres.reports.instrument_error_sigmas`) a column of those."""
    if not isinstance(errors, InstrumentErrors):
        raise ValueError(f"format_instrument_errors needs an InstrumentErrors, got {type(errors).__name__}")
    if reference is not None and not isinstance(reference, InstrumentErrors):
        raise ValueError(f"reference must be an InstrumentErrors or None, got {type(reference).__name__}")
    if sigmas is not None and not isinstance(sigmas, InstrumentErrors):
        raise ValueError(f"sigmas must be an InstrumentErrors or None, got {type(sigmas).__name__}")
    diff = errors.difference(reference) if reference is not None else None
    head = "| quantity | value | value |" + (" difference |" if diff else "") + (" std |" if sigmas else "")
    rule = "| :--- | ---: | ---: |" + (" ---: |" if diff else "") + (" ---: |" if sigmas else "")

    def std(name: str) -> str:
        if sigmas is None:
            return ""
        value = getattr(sigmas, name)
        if name == "vertical_axis_tilt_direction":
            cell = f"{math.degrees(value):.3f} deg" if tilted_enough else "n/a"
        elif name in ANGLE_FIELDS or name == "camera_rotation":
            cell = f"{_fmt(value, from_radians(1.0, 'arcsec'), 3).replace('+', '')} \""
        elif name in ("edm_scale_ppm", "edm_cyclic"):
            cell = "(sensor terms)"
        else:
            cell = f"{_fmt(value, 1e3, 4).replace('+', '')} mm"
        return f" {cell} |"
    tilted_enough = abs(errors.vertical_axis_tilt) * from_radians(1.0, "arcsec") >= TILT_DIRECTION_MIN_ARCSEC
    lines = ([title, ""] if title else []) + [head, rule]
    arcsec, mgon = from_radians(1.0, "arcsec"), from_radians(1.0, "mgon")
    def present(name):
        zero = {"edm_scale_ppm": 0.0, "edm_cyclic": (0.0, 0.0, 0.0)}[name]
        return getattr(errors, name) != zero or (reference is not None and getattr(reference, name) != zero)

    for name, label in _LABELS.items():
        value = getattr(errors, name)
        if name in ("edm_scale_ppm", "edm_cyclic"):
            if not present(name):
                continue  # rows of reading errors only for instruments that have them
            if name == "edm_scale_ppm":
                cells = [f"{value:+.3f} ppm", f"{value:+.3f} mm/km"]
                extra = f"{float(diff[name]):+.4f} ppm" if diff else ""
            else:
                a, w, p = value
                cells = [f"{a * 1e3:+.4f} mm", f"{w:.4f} m, {math.degrees(p):+.2f} deg"]
                extra = f"{float(diff[name]) * 1e6:.4f} um" if diff else ""
            lines.append(f"| {label} | {cells[0]} | {cells[1]} |" + (f" {extra} |" if diff else "") + std(name))
            continue
        if name == "vertical_axis_tilt_direction":
            tilted = abs(errors.vertical_axis_tilt) * arcsec >= TILT_DIRECTION_MIN_ARCSEC
            cells = ([f"{math.degrees(value):.3f} deg", f"{from_radians(value, 'gon'):.4f} gon"] if tilted
                     else ["n/a", "n/a"])
            both = tilted and (reference is None
                               or abs(reference.vertical_axis_tilt) * arcsec >= TILT_DIRECTION_MIN_ARCSEC)
            extra = (f"{math.degrees(float(diff[name])):+.3f} deg" if both else "n/a") if diff else ""
        elif name in ANGLE_FIELDS or name == "camera_rotation":
            cells = [f"{_fmt(value, arcsec, 3)} \"", f"{_fmt(value, mgon, 4)} mgon"]
            extra = f"{_fmt(diff[name], arcsec, 4)} \"" if diff else ""
        else:
            cells = [f"{_fmt(value, 1e3, 4)} mm", f"{_fmt(value, 1e6, 1)} um"]
            extra = f"{_fmt(diff[name], 1e6, 4)} um" if diff else ""
        lines.append(f"| {label} | {cells[0]} | {cells[1]} |" + (f" {extra} |" if diff else "") + std(name))
    for name, label in _ENCODER_LABELS.items():
        terms = {h: (a, p) for h, a, p in getattr(errors, name)}
        ref = {h for h, _, _ in getattr(reference, name)} if reference is not None else set()
        for h in sorted(set(terms) | ref):
            a, p = terms.get(h, (0.0, 0.0))
            cells = [f"{a * arcsec:.3f} \"", f"phase {math.degrees(p):+.2f} deg"]
            extra = f"{diff[name][h] * arcsec:.4f} \"" if diff else ""
            lines.append(f"| {label}, harmonic {h} (amplitude) | {cells[0]} | {cells[1]} |"
                         + (f" {extra} |" if diff else "") + (" (sensor terms) |" if sigmas else ""))
    return "\n".join(lines)
