"""The paper's acquisition protocol (Sec. 3.1.2, 3.1.10-3.1.11, 4) and evaluation grids (Sec. 5).

`record` drives an instrument through the two single-joint sweeps the geometric extraction needs
and measures, at every position, the EDM at two distances and the camera at three pixels:

* joint-1 sweep (sweep = 1): theta = theta_joint1 (pi/2), phi = 2 pi k / n, k = 0..n-1 — the full
  circle [0, 2 pi) without its duplicate endpoint 2 pi;
* joint-2 sweep (sweep = 2): phi = phi_joint2 (0), theta = pi k / (n - 1), k = 0..n-1 — both ends
  of [0, pi] included (paper Sec. 4: "varying theta from 0 to pi"). The poles are harmless for
  the extraction: the EDM and camera points do not lie on the trunnion axis, so theta = 0 and
  theta = pi are two distinct, well-conditioned points of the joint-2 circle. A real instrument
  cannot look through its own base near theta = pi (Fig. 12); pass ``joint2_range`` to narrow
  the sweep for hardware;
* EDM: F_EDM(phi, theta, d) for d in edm_distances (1 m, 2 m; Sec. 3.1.11);
* camera: F_CAM(phi, theta, u, cam_distance) for u = c, c + (delta, 0), c + (0, delta) with c the
  principal point the device reports and delta = pixel_offset = 1 px (eq. 67 with u_3 corrected,
  ray length 1 m; Sec. 3.1.10).

`evaluation_grid` spans the full control space with the critical regions of Sec. 5 (theta near 0
and theta in [3/4 pi, pi]) excluded by default; `record_grid` measures the same points there.

Faces (Sec. 5 "Faces"): ``record(driver, faces=(1, 2))`` adds, after the face-I positions, the
face-II positions of both sweeps, (phi + pi, 2 pi - theta) mod 2 pi (Hz + 200 gon,
V_II = 400 gon - V_I), flagged ``face = 2`` in the Recording and keeping their sweep label. The
geometric extraction needs the face-I sweeps (``recording.face_one()``: each sweep must hold the
other control fixed); the refinement (`rtsceres.optimize`) uses every position of both faces,
which is what separates collimation and tilting-axis effects from the rest of the model.

Zoom levels: ``record(driver, zoom=k)`` records the camera points with zoom level k
(``driver.backproject(..., zoom=k)``, intrinsics ``driver.zoom_camera(k)``); the Recording notes
the level (``recording.zoom``). `rtsceres.calibration.zoom.record_zooms` records every level.

Angles are checked to lie within two turns (|angle| <= 4 pi): larger values are degrees.

The instrument (``driver``) needs ``measure_edm(phi, theta, d)``, ``backproject(phi, theta, u, v,
d)`` that broadcast like numpy and return (..., 3) points, and a ``camera`` with a
``principal_point``: `rtsceres.VirtualRTS` is one; an adapter around a real instrument's SDK can
be another.
"""

from __future__ import annotations

import math
from typing import Optional, Protocol, Sequence, Tuple

import numpy as np

from rtsceres.common.limits import check_output_bytes
from rtsceres.common.validation import MAX_CONTROL_ANGLE, wrap
from rtsceres.calibration.recording import FACES, Recording

__all__ = ["Instrument", "record", "protocol_controls", "protocol_pixels", "check_options", "evaluation_grid", "record_grid", "image_grid_pixels", "DEFAULT_CRITICAL_ZENITH",
           "MAX_N_PER_JOINT", "BYTES_PER_POINT"]

#: Default zenith margin of the critical region (Sec. 5): 5 degrees. Near the zenith Hz is
#: ill-defined (the spherical model's pole); 5 degrees keeps the first theta row of the default
#: 30-row grid (6.2 degrees) and drops only the pole row itself.
DEFAULT_CRITICAL_ZENITH = math.radians(5.0)

#: The most positions per joint sweep `record` and `record_geocom` accept: 10^6 per sweep is far
#: beyond any calibration (the paper uses 15; a real instrument needs seconds per position, so
#: 10^6 is weeks) and its control arrays stay small (~100 MB); a larger count is a typing error.
MAX_N_PER_JOINT = 10**6

#: What one measured point costs `record` / `record_grid` in memory: the (x, y, z) result in
#: float64 (24 bytes), the broadcast controls, distances and pixels it is computed from and the
#: simulator's working copies. Counted generously (8 such arrays) so that the estimate bounds the
#: real use; checked against `rtsceres.common.limits.MAX_OUTPUT_BYTES` before anything is measured.
BYTES_PER_POINT = 8 * 3 * 8


class Instrument(Protocol):
    """What `record` needs from an instrument (the device API of Sec. 3.1.2)."""

    camera: object

    def measure_edm(self, phi, theta, d) -> np.ndarray: ...

    def backproject(self, phi, theta, u, v, d) -> np.ndarray: ...


def check_options(edm_distances, cam_distance, pixel_offset):
    """(EDM distances (De,), ray length, pixel offset) checked: ValueError says what is wrong."""
    try:
        ed = np.array(edm_distances, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise ValueError(f"edm_distances must be numbers in metres, got {edm_distances!r}") from None
    if ed.size == 0 or not np.all(np.isfinite(ed)) or np.any(ed <= 0):
        raise ValueError(f"edm_distances must be one or more finite distances > 0 m, got {ed.tolist()}")
    if not _finite(cam_distance) or float(cam_distance) <= 0:
        raise ValueError(f"cam_distance must be a finite ray length > 0 m, got {cam_distance!r}")
    if not _finite(pixel_offset) or float(pixel_offset) == 0:
        raise ValueError(f"pixel_offset must be a finite non-zero number of pixels, got {pixel_offset!r}")
    return ed, float(cam_distance), float(pixel_offset)


def _finite(x) -> bool:
    try:
        return math.isfinite(float(x))
    except (TypeError, ValueError):
        return False


def _angle(value, key: str) -> float:
    if isinstance(value, bool) or not _finite(value):
        raise ValueError(f"{key} must be a finite angle in radians, got {value!r}")
    x = float(value)
    if abs(x) > MAX_CONTROL_ANGLE:
        raise ValueError(
            f"{key} = {x!r} rad is more than two turns (4 pi): degrees passed as radians? use "
            f"rtsceres.common.units.to_radians({x!r}, 'deg')"
        )
    return x


def _check_driver(driver) -> None:
    for method in ("measure_edm", "backproject"):
        if not callable(getattr(driver, method, None)):
            raise ValueError(
                f"driver must offer the device API of Sec. 3.1.2 (measure_edm, backproject, camera); "
                f"{type(driver).__name__} has no {method}()"
            )


def _zoom_options(driver, zoom, camera):
    """(backproject keyword arguments, intrinsics, the zoom level to note in the Recording)."""
    if zoom is None:
        cam = getattr(driver, "camera", None) if camera is None else camera
        levels = getattr(driver, "zoom_levels", 1)
        noted = int(driver.zoom) if isinstance(levels, int) and levels > 1 else None
        return {}, cam, noted
    if isinstance(zoom, bool) or not isinstance(zoom, (int, np.integer)) or zoom < 1:
        raise ValueError(f"zoom must be None or an integer zoom level >= 1, got {zoom!r}")
    if not callable(getattr(driver, "zoom_camera", None)):
        raise ValueError(f"zoom={zoom}: the driver {type(driver).__name__} has no zoom levels (no zoom_camera())")
    cam = driver.zoom_camera(int(zoom)) if camera is None else camera
    return {"zoom": int(zoom)}, cam, int(zoom)


def _check_faces(faces) -> tuple:
    try:
        out = tuple(faces)
    except TypeError:
        raise ValueError(f"faces must be a sequence of 1 (face I) and/or 2 (face II), got {faces!r}") from None
    if not out or any(isinstance(f, bool) or f not in FACES for f in out) or len(set(out)) != len(out):
        raise ValueError(f"faces must be (1,), (2,), (1, 2) or (2, 1) (face I, face II), got {faces!r}")
    return tuple(int(f) for f in out)


def _grid_size(image_grid) -> int:
    """nu nv of an image grid (nu, nv), checked as `image_grid_pixels` checks it."""
    try:
        nu, nv = image_grid
    except (TypeError, ValueError):
        raise ValueError(f"image_grid must be (nu, nv), two integers >= 2, got {image_grid!r}") from None
    if not all(isinstance(n, (int, np.integer)) and not isinstance(n, bool) and n >= 2 for n in (nu, nv)):
        raise ValueError(f"image_grid must be (nu, nv), two integers >= 2 (corners included), got {image_grid!r}")
    return int(nu) * int(nv)


def image_grid_pixels(camera, image_grid) -> np.ndarray:
    """The (nu nv, 2) pixel centres of an nu x nv grid over the whole image of `camera`, corners
    included: u = linspace(0, W - 1, nu), v = linspace(0, H - 1, nv), u varying fastest."""
    check_output_bytes(_grid_size(image_grid), 2 * 8 * 4, f"an image grid of {image_grid[0]} x {image_grid[1]} pixels",
                       "use a coarser image_grid")
    nu, nv = image_grid
    if not (camera.width > 0 and camera.height > 0):
        raise ValueError("image_grid needs the camera's image size; its width and height are 0 (unknown)")
    u, v = np.meshgrid(np.linspace(0.0, camera.width - 1.0, int(nu)), np.linspace(0.0, camera.height - 1.0, int(nv)))
    return np.stack([u.ravel(), v.ravel()], axis=1)


def protocol_pixels(camera, pixel_offset: float, image_grid=None) -> np.ndarray:
    """The protocol's pixels (K, 2): the principal point c, c + (delta, 0), c + (0, delta)
    (delta = pixel_offset), then the image grid's (`image_grid_pixels`) if given."""
    c = np.asarray(camera.principal_point, dtype=float).reshape(2)
    pixels = np.array([c, c + [pixel_offset, 0.0], c + [0.0, pixel_offset]])
    if image_grid is not None:
        pixels = np.concatenate([pixels, image_grid_pixels(camera, image_grid)])
    return pixels


def _measure(driver, phi, theta, sweep, edm_distances, cam_distance, pixel_offset, camera, face=None,
             zoom=None, image_grid=None) -> Recording:
    _check_driver(driver)
    ed, cd, delta = check_options(edm_distances, cam_distance, pixel_offset)
    n_pixels = 3 + (_grid_size(image_grid) if image_grid is not None else 0)
    check_output_bytes(phi.size * (ed.size + n_pixels), BYTES_PER_POINT,
                       f"a recording of {phi.size} positions x ({ed.size} EDM distances + {n_pixels} pixels)",
                       "record fewer positions, distances or pixels (a smaller image_grid)")
    extra, cam, noted_zoom = _zoom_options(driver, zoom, camera)
    if cam is None or not hasattr(cam, "principal_point"):
        raise ValueError("the driver reports no camera (with a principal_point); pass camera=CameraIntrinsics(...)")
    pixels = protocol_pixels(cam, delta, image_grid)
    edm_points = np.asarray(driver.measure_edm(phi[:, None], theta[:, None], ed[None, :]), dtype=float)
    cam_points = np.asarray(
        driver.backproject(phi[:, None], theta[:, None], pixels[None, :, 0], pixels[None, :, 1], cd, **extra),
        dtype=float,
    )
    for label, points, k in (("measure_edm", edm_points, ed.size), ("backproject", cam_points, len(pixels))):
        if points.size != phi.size * k * 3:
            raise ValueError(
                f"driver.{label} returned {points.shape} for {phi.size} positions x {k}; it must broadcast like "
                "numpy and return (..., 3) points"
            )
    return Recording(
        phi=phi,
        theta=theta,
        sweep=sweep,
        edm_distances=ed,
        edm_points=edm_points.reshape(phi.size, ed.size, 3),
        pixels=pixels,
        cam_distance=cd,
        cam_points=cam_points.reshape(phi.size, len(pixels), 3),
        camera=cam,
        face=face,
        zoom=noted_zoom,
    )


def protocol_controls(n_per_joint: int = 15, *, theta_joint1: float = math.pi / 2, phi_joint2: float = 0.0,
                      joint2_range: Tuple[float, float] = (0.0, math.pi), faces: Sequence[int] = (1,)):
    """(phi, theta, sweep, face) arrays of `record`'s positions (its docstring), checked: the
    positions every route of the protocol visits (`rtsceres.geocom.recorder.record_geocom` too)."""
    if isinstance(n_per_joint, bool) or not isinstance(n_per_joint, (int, np.integer)) or n_per_joint < 3:
        raise ValueError(f"n_per_joint must be an integer >= 3 (a circle needs three points), got {n_per_joint!r}")
    if n_per_joint > MAX_N_PER_JOINT:
        raise ValueError(f"n_per_joint = {n_per_joint} is more than MAX_N_PER_JOINT = {MAX_N_PER_JOINT} positions per "
                         "sweep; a calibration needs tens (the paper: 15)")
    theta_joint1 = _angle(theta_joint1, "theta_joint1")
    phi_joint2 = _angle(phi_joint2, "phi_joint2")
    try:
        lo, hi = (float(x) for x in joint2_range)
    except (TypeError, ValueError):
        raise ValueError(f"joint2_range must be (theta_start, theta_end) in radians, got {joint2_range!r}") from None
    if not (math.isfinite(lo) and math.isfinite(hi) and lo != hi):
        raise ValueError(f"joint2_range must be two different finite angles, got {joint2_range!r}")
    lo, hi = _angle(lo, "joint2_range[0]"), _angle(hi, "joint2_range[1]")
    faces = _check_faces(faces)
    n = int(n_per_joint)
    phi1 = 2.0 * math.pi * np.arange(n) / n
    theta2 = np.linspace(lo, hi, n)
    phi_f1 = np.concatenate([phi1, np.full(n, phi_joint2)])
    theta_f1 = np.concatenate([np.full(n, theta_joint1), theta2])
    phi_parts, theta_parts = [], []
    for f in faces:
        if f == 1:
            phi_parts.append(phi_f1)
            theta_parts.append(theta_f1)
        else:
            phi_parts.append(wrap(phi_f1 + math.pi))
            theta_parts.append(wrap(2.0 * math.pi - theta_f1))
    phi = np.concatenate(phi_parts)
    theta = np.concatenate(theta_parts)
    sweep = np.tile(np.repeat([1, 2], n), len(faces))
    face = np.repeat(faces, 2 * n)
    return phi, theta, sweep, face


def record(
    driver: Instrument,
    n_per_joint: int = 15,
    *,
    edm_distances: Sequence[float] = (1.0, 2.0),
    cam_distance: float = 1.0,
    pixel_offset: float = 1.0,
    theta_joint1: float = math.pi / 2,
    phi_joint2: float = 0.0,
    joint2_range: Tuple[float, float] = (0.0, math.pi),
    camera=None,
    faces: Sequence[int] = (1,),
    zoom: Optional[int] = None,
    image_grid: Optional[Tuple[int, int]] = None,
) -> Recording:
    """Run the acquisition protocol of Sec. 3.1.2 / 4 (see the module docstring).

    Returns a `Recording` with 2 n_per_joint positions per face: first the joint-1 sweep
    (sweep = 1, theta = theta_joint1, phi = 2 pi k / n), then the joint-2 sweep (sweep = 2,
    phi = phi_joint2, theta = linspace(*joint2_range, n)). n_per_joint >= 3 (a circle needs three
    points; the paper uses 15). `camera` overrides the intrinsics taken from ``driver.camera``.
    faces: (1,) (default, the paper's protocol), (1, 2) to add the face-II positions of both sweeps
    ((phi + pi, 2 pi - theta) mod 2 pi, flagged face = 2, in the order given), or (2,).
    zoom: the zoom level for the camera points (None: the driver's current one).
    image_grid: (nu, nv) to record, after the paper's three pixels, an nu x nv grid of pixels
        over the whole image, corners included (`image_grid_pixels`): the paper's pixels near the
        principal point cannot see lens distortion. Denser protocols for the encoders' harmonics
        and the EDM's cyclic error: more positions (n_per_joint) and more edm_distances.
    """
    phi, theta, sweep, face = protocol_controls(n_per_joint, theta_joint1=theta_joint1, phi_joint2=phi_joint2,
                                                joint2_range=joint2_range, faces=faces)
    return _measure(driver, phi, theta, sweep, edm_distances, cam_distance, pixel_offset, camera, face=face,
                    zoom=zoom, image_grid=image_grid)


def evaluation_grid(
    n_phi: int = 60,
    n_theta: int = 30,
    *,
    exclude_critical: bool = True,
    critical_zenith: float = DEFAULT_CRITICAL_ZENITH,
    critical_nadir: float = 3.0 * math.pi / 4.0,
) -> Tuple[np.ndarray, np.ndarray]:
    """(phi, theta), flat arrays over the full control space.

    phi = 2 pi k / n_phi (k = 0..n_phi-1, [0, 2 pi) without the duplicate 2 pi) and
    theta = linspace(0, pi, n_theta) (both poles included), combined phi-major (phi varies
    slowest: index = k * n_theta' + j). With exclude_critical (default) the critical regions of
    Sec. 5 are dropped: theta < critical_zenith (default 5 degrees, the zenith pole where Hz is
    ill-defined) and theta >= critical_nadir (default 3/4 pi, including the non-measurable region
    below the instrument, Fig. 12). The default grid has 60 x 30 = 1800 positions, 60 x 21 = 1260
    after exclusion.
    """
    for key, value in (("n_phi", n_phi), ("n_theta", n_theta)):
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
            raise ValueError(f"{key} must be a positive integer, got {value!r}")
    if n_theta < 2:
        raise ValueError(f"n_theta must be >= 2 to span [0, pi], got {n_theta}")
    for key, value in (("critical_zenith", critical_zenith), ("critical_nadir", critical_nadir)):
        _angle(value, key)
    check_output_bytes(float(n_phi) * float(n_theta), 2 * 8 * 4, f"an evaluation grid of {n_phi} x {n_theta} positions",
                       "use a coarser grid")
    phi1 = 2.0 * math.pi * np.arange(int(n_phi)) / int(n_phi)
    theta1 = np.linspace(0.0, math.pi, int(n_theta))
    if exclude_critical:
        if not (0.0 <= critical_zenith < critical_nadir):
            raise ValueError(
                f"need 0 <= critical_zenith < critical_nadir, got {critical_zenith!r} and {critical_nadir!r}"
            )
        theta1 = theta1[(theta1 >= critical_zenith) & (theta1 < critical_nadir)]
        if theta1.size == 0:
            raise ValueError(
                "the critical regions exclude every theta of the grid; use a finer grid or smaller margins"
            )
    phi, theta = np.meshgrid(phi1, theta1, indexing="ij")
    return phi.reshape(-1), theta.reshape(-1)


def record_grid(
    driver: Instrument,
    phi,
    theta,
    *,
    edm_distances: Sequence[float] = (1.0, 2.0),
    cam_distance: float = 1.0,
    pixel_offset: float = 1.0,
    camera=None,
    zoom: Optional[int] = None,
    image_grid: Optional[Tuple[int, int]] = None,
) -> Recording:
    """Measure like `record` (EDM at edm_distances, camera at c, c + (delta, 0), c + (0, delta),
    and with image_grid=(nu, nv) a pixel grid over the whole image) at the positions (phi, theta)
    (broadcast together, flattened); sweep = 0 everywhere; face 1 for theta in [0, pi]
    (mod 2 pi), else 2; zoom as for `record`."""
    try:
        p, t = np.broadcast_arrays(np.asarray(phi, dtype=float), np.asarray(theta, dtype=float))
    except (TypeError, ValueError) as exc:
        raise ValueError(f"phi and theta must be arrays of angles that broadcast together ({exc})") from None
    p, t = p.reshape(-1).copy(), t.reshape(-1).copy()
    for key, arr in (("phi", p), ("theta", t)):
        if not np.all(np.isfinite(arr)):
            raise ValueError(f"{key} contains NaN or Inf")
        if arr.size and float(np.max(np.abs(arr))) > MAX_CONTROL_ANGLE:
            raise ValueError(
                f"{key} has an angle of {float(np.max(np.abs(arr))):.6g} rad, more than two turns (4 pi): degrees "
                "passed as radians? convert with rtsceres.common.units.to_radians(x, 'deg')"
            )
    face = np.where(wrap(t) <= math.pi, 1, 2)
    return _measure(driver, p, t, np.zeros(p.size, dtype=np.int64), edm_distances, cam_distance, pixel_offset, camera,
                    face=face, zoom=zoom, image_grid=image_grid)
