"""Reflectorless EDM scans of the surfaces of a `Scene`: what a scanning total station measures.

``scan(model, phi, theta, scene)`` casts the EDM ray of every pointing (phi, theta) -- from the
origin t of the model's EDM tool pose along its axis z, the line of ``edm_point(phi, theta, d) =
t + d z`` (eq. 11, 74) -- to the first surface and returns the distance reading of it, the point
``edm_point(phi, theta, distance)``, a return intensity and the id of the surface hit. Without
noise the points lie on the surfaces to round-off; with an EDM reading error in the model
(``model.edm``) the distance is the reading of the true distance D, ``model.edm.reading(D)``, as
the instrument would report it, and the point still t + D z.

The rays are made and cast in C++ (``RayScene.scan_edm``), in packets of neighbouring pointings:
of a grid, along the axis on which the elevation changes less (on level ground neighbours in
elevation land far apart near the horizon, neighbours in azimuth do not, and a packet traverses
fastest when its rays meet the scene close together).

Noise (`NoiseModel`): the pointing error turns the ray actually cast (angle noise added to phi and
theta; the point is reported at the commanded angles, as an instrument reports them), the EDM
error ``a + b ppm`` is added to the distance, both from the noise's seeded generator (or `seed`).

Intensity: ``reflectivity x |cos(incidence)|`` of the surface hit (a Lambertian return, without the
range fall-off a receiver's gain control removes), 0 for a miss.

Prisms (`rtsceres.scene.prisms`): a ray that crosses a prism's aperture before any surface measures the
prism: the distance along the ray to its reference point plus ``prism_constant - prism.constant``
(the instrument's prism-constant setting against the prism's, Leica's convention; 0: set for the
standard circular prism), intensity `rtsceres.scene.prisms.PRISM_INTENSITY`, and the hit id of the
prism's aperture surface (named like the prism).
"""

from __future__ import annotations

import dataclasses
from typing import Optional

import numpy as np

from rtsceres.common.atomic_files import atomic_open
from rtsceres.common.limits import check_output_bytes, integer_in
from rtsceres.scene.prisms import PRISM_INTENSITY, prism_hits
from rtsceres.scene.ray_casting import cast

__all__ = ["ScanResult", "scan", "check_scan_size"]

#: Memory per pointing of a scan, bytes: the angles (with noise, the angles cast and the draws:
#: 48), the caster's distance, hit, intensity and point (44); with prisms the tool poses (128,
#: dropped once their origins and axes are copied: 48) and then the prisms' hits and their
#: temporaries (~120); with noise or prisms the points placed again at the commanded angles and
#: their temporaries (~72); rounded up.
SCAN_BYTES_PER_POINTING = 384
#: Threads of the ray caster at most (0: all cores).
MAX_THREADS = 1024


def check_scan_size(pointings: float) -> None:
    """ValueError if a scan of `pointings` pointings would need more than MAX_OUTPUT_BYTES."""
    check_output_bytes(pointings, SCAN_BYTES_PER_POINTING, f"a scan of {pointings:.0f} pointings",
                       "scan fewer pointings (a coarser grid, or the region in parts)")


@dataclasses.dataclass(frozen=True)
class ScanResult:
    """A scan of shape S (the broadcast shape of phi and theta): ``points`` (S + (3,)) reference
    frame (m), ``distance`` (S) m, ``intensity`` (S) in [0, 1], ``hit`` (S) int32 index into
    ``names`` (the scene's surfaces). Where nothing was hit, ``hit`` is -1, ``distance`` inf,
    ``points`` NaN and ``intensity`` 0: select with ``valid``."""

    phi: np.ndarray
    theta: np.ndarray
    points: np.ndarray
    distance: np.ndarray
    intensity: np.ndarray
    hit: np.ndarray
    names: tuple

    @property
    def valid(self) -> np.ndarray:
        return self.hit >= 0

    def save_ply(self, path, *, overwrite: bool = False) -> None:
        """The hit points as a binary little-endian PLY point cloud: x, y, z (double, m),
        intensity (float) and hit (int, the surface index; the surface names are comments)."""
        mask = self.valid
        pts, inten, hit = self.points[mask], self.intensity[mask], self.hit[mask]
        header = ["ply", "format binary_little_endian 1.0", "comment rtsceres scan"]
        header += [f"comment surface {i} {name}" for i, name in enumerate(self.names)]
        header += [f"element vertex {len(pts)}", "property double x", "property double y", "property double z",
                   "property float intensity", "property int hit", "end_header"]
        record = np.dtype([("x", "<f8"), ("y", "<f8"), ("z", "<f8"), ("intensity", "<f4"), ("hit", "<i4")])
        data = np.empty(len(pts), dtype=record)
        data["x"], data["y"], data["z"] = pts[:, 0], pts[:, 1], pts[:, 2]
        data["intensity"], data["hit"] = inten, hit
        with atomic_open(path, overwrite=overwrite, binary=True) as f:
            f.write(("\n".join(header) + "\n").encode("ascii"))
            f.write(data.tobytes())


def _names_safe(names):
    for name in names:
        if any(c in name for c in "\r\n"):
            raise ValueError(f"surface name {name!r} contains a line break; PLY comments cannot hold it")


def _grid(shape):
    """(rows, cols) of the 2-D grid a scan of broadcast shape `shape` is cast as: the last axis
    its columns, the others flattened into rows."""
    cols = shape[-1] if shape else 1
    rows = int(np.prod(shape[:-1], dtype=np.int64)) if len(shape) > 1 else 1
    return rows, cols


def _packets_along_rows(theta) -> bool:
    """Whether a grid's rows (2-D `theta`) are its neighbours in azimuth: the elevation changes
    less from one row to the next than from one column to the next (module docstring)."""
    rows, cols = theta.shape
    if rows < 2 or cols < 2:
        return cols < 2
    return abs(theta[1, 0] - theta[0, 0]) < abs(theta[0, 1] - theta[0, 0])


def _prism_pass(scene, model, tool, cast_phi, cast_theta, distance, hit, intensity, reflectivity, names,
                prism_constant, threads):
    """The measurements of the rays that cross a prism's aperture before any surface (module
    docstring), in place: `distance` (true distances), `hit`, `intensity`."""
    prisms = scene.prisms
    poses = model.tool_pose(tool, cast_phi, cast_theta)
    origin, unit = poses[..., :3, 3].copy(), poses[..., :3, 2].copy()
    del poses   # 128 bytes a pointing: dropped before the prisms' temporaries are made
    k, plane, along = prism_hits(prisms, origin, unit)
    index = {name: i for i, name in enumerate(names)}
    surface_of = np.array([index[p.name] for p in prisms])
    # the caster's polygon is inscribed in the exact disc, but it finds hits in single
    # precision: a ray it sees on a polygon that misses every exact disc goes on past it
    on_disc = np.isin(hit, surface_of)
    for _ in range(len(prisms)):
        past = on_disc & (k < 0)
        if not past.any():
            break
        step = distance[past] * (1 + 1e-6) + 1e-6     # beyond the polygon, before anything else
        again = cast(scene, origin[past] + step[:, None] * unit[past], unit[past], threads=threads)
        distance[past] = np.where(again.hit >= 0, step + again.distance, np.inf)
        hit[past] = again.hit
        intensity[past] = reflectivity[again.hit] * again.cosine
        on_disc = np.isin(hit, surface_of)
    wins = (k >= 0) & ((plane < distance) | on_disc)
    measured = along + (float(prism_constant) - np.array([p.constant for p in prisms] + [0.0])[k])
    distance[wins] = measured[wins]
    hit[wins] = surface_of[k[wins]]
    intensity[wins] = PRISM_INTENSITY


def scan(model, phi, theta, scene, *, tool: str = "edm", noise=None, seed: Optional[int] = None,
         prism_constant: float = 0.0, threads: int = 0) -> ScanResult:
    """EDM measurements of `scene`'s surfaces and prisms at pointings (phi, theta) (rad,
    broadcast together) with `model`'s EDM `tool` (module docstring). `noise`: a `NoiseModel`
    (its angle and distance terms; `seed` overrides its seed), None for exact measurements;
    `prism_constant`: the instrument's prism-constant setting (m, Leica's convention)."""
    if isinstance(prism_constant, bool) or not isinstance(prism_constant, (int, float, np.integer, np.floating)) \
            or not np.isfinite(prism_constant) or abs(prism_constant) > 1.0:
        raise ValueError(f"prism_constant must be the instrument's setting in metres (e.g. 0.0231), got {prism_constant!r}")
    try:
        threads = integer_in(threads, "threads", 0, MAX_THREADS, "(0: all cores)")
    except TypeError as exc:
        raise ValueError(str(exc)) from None
    phi_a, theta_a = np.asarray(phi, dtype=float), np.asarray(theta, dtype=float)
    try:
        shape = np.broadcast_shapes(phi_a.shape, theta_a.shape)
    except ValueError:
        raise ValueError(f"phi and theta must broadcast together, got shapes {phi_a.shape} and {theta_a.shape}") from None
    check_scan_size(float(np.prod(shape, dtype=float)))
    # finite angles are checked by scan_edm (ValueError naming the pointing) before it writes
    phi_a, theta_a = (a.copy(order="C") for a in np.broadcast_arrays(phi_a, theta_a))
    # one snapshot of the model: another thread may reassign its tools meanwhile, and the rays
    # and the points below must come from the same model (docs/reliability.md, "Thread safety")
    model = model.copy()
    names = tuple(s.name for s in scene.surfaces)
    _names_safe(names)
    rng = None
    cast_phi, cast_theta = phi_a, theta_a
    if noise is not None:
        from rtsceres.common.noise import NoiseModel

        noise = NoiseModel.coerce(noise)
        rng = np.random.default_rng(noise.seed if seed is None else seed)
        if noise.angle > 0:
            cast_phi = phi_a + rng.normal(0.0, noise.angle, phi_a.shape)
            cast_theta = theta_a + rng.normal(0.0, noise.angle, theta_a.shape)
    grid = _grid(shape)
    reflectivity = np.array([s.reflectivity for s in scene.surfaces] + [0.0])
    distance, hit, intensity, points = scene.ray_scene().scan_edm(
        model, tool, cast_phi.reshape(grid), cast_theta.reshape(grid), reflectivity[:-1],
        _packets_along_rows(theta_a.reshape(grid)), threads)
    distance, hit, intensity, points = distance.reshape(shape), hit.reshape(shape), intensity.reshape(shape), \
        points.reshape(shape + (3,))
    if scene.prisms:
        _prism_pass(scene, model, tool, cast_phi, cast_theta, distance, hit, intensity, reflectivity, names,
                    prism_constant, threads)
    valid = hit >= 0
    # the rays' own points stand unless a noise or a prism moved the reading off the ray cast
    recompute = bool(scene.prisms) or rng is not None
    if not model.edm.is_zero:
        distance[valid] = model.edm.reading(distance[valid])
    if rng is not None and (noise.distance > 0 or noise.distance_ppm > 0):
        sigma = noise.distance + 1e-6 * noise.distance_ppm * np.abs(np.where(valid, distance, 0.0))
        distance = np.where(valid, distance + rng.normal(0.0, 1.0, distance.shape) * sigma, distance)
    if recompute:
        points = np.full(phi_a.shape + (3,), np.nan)
        if valid.any():
            points[valid] = model.edm_point(phi_a[valid], theta_a[valid], distance[valid], tool)
    return ScanResult(phi_a, theta_a, points, distance, intensity, hit, names)
