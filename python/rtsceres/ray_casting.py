"""Rays against the surfaces of a `Scene`: the shared step of `render` and `scan`.

`cast(scene, origins, directions)` asks the C++ core (`rtsceres._core.RayScene`: Intel Embree in
single precision, every hit refined in double precision on its triangle) for the first surface
along each ray. ``origin + distance * direction / |direction|`` then lies on the surface to
round-off (1e-14 m at 100 m, far below the 1e-9 m a simulator of a survey instrument needs).
"""

from __future__ import annotations

import dataclasses

import numpy as np

__all__ = ["RayHits", "cast", "shade"]


@dataclasses.dataclass(frozen=True)
class RayHits:
    """First hits of rays of shape S: ``distance`` (S) m along the unit direction (inf for a miss),
    ``hit`` (S) int32 surface index into ``names`` (-1 for a miss), ``triangle`` (S) int32,
    ``barycentric`` (S + (2,)) and ``cosine`` (S) |cos| of the angle of incidence (0 for a miss)."""

    distance: np.ndarray
    hit: np.ndarray
    triangle: np.ndarray
    barycentric: np.ndarray
    cosine: np.ndarray
    names: tuple


def cast(scene, origins, directions, *, threads: int = 0) -> RayHits:
    """First hits of rays from `origins` along `directions` (broadcast together, (..., 3))."""
    o, d = np.broadcast_arrays(np.asarray(origins, dtype=float), np.asarray(directions, dtype=float))
    if o.shape[-1:] != (3,):
        raise ValueError(f"origins and directions must end in a dimension of 3, got {o.shape}")
    shape = o.shape[:-1]
    distance, hit, triangle, barycentric, cosine = scene.ray_scene().cast(
        o.reshape(-1, 3), d.reshape(-1, 3), threads)
    return RayHits(distance.reshape(shape), hit.reshape(shape), triangle.reshape(shape),
                   barycentric.reshape(shape + (2,)), cosine.reshape(shape),
                   tuple(s.name for s in scene.surfaces))


def shade(scene, hits: RayHits, background: float) -> np.ndarray:
    """Grey level of each hit (albedo x texture of its surface), `background` for a miss."""
    out = np.full(hits.hit.shape, float(background))
    for i, surface in enumerate(scene.surfaces):
        mask = hits.hit == i
        if mask.any():
            out[mask] = surface.shade(hits.triangle[mask], hits.barycentric[mask])
    return out
