"""Surfaces of a scene: triangle meshes with a material, for the camera and the reflectorless EDM.

A `Surface` is a triangle mesh in the reference frame (metres): vertices (V, 3), triangles (T, 3)
(vertex indices), optional texture coordinates (V, 2) interpolated across each triangle, and its
material:

- ``texture``: what the camera sees (`rtsceres.scene.textures`), or None for a uniform surface;
- ``albedo``: the grey level (no texture) or the texture's scale, in [0, 1]; or an RGB triple
  of them (a coloured surface: ``render(..., color=True)`` shows it in colour, a grey render
  its Rec. 601 grey, 0.299 R + 0.587 G + 0.114 B);
- ``reflectivity``: the fraction of the EDM's signal the surface returns, in [0, 1] (scan
  intensity).

`Surface.quad` builds the parallelogram ``origin + s u_edge + t v_edge``, (s, t) in [0, 1]^2,
with its texture's top-left corner at ``origin`` (s along the columns, t along the rows);
`Surface.from_file` loads OBJ / OFF / PLY / STL / glTF meshes through trimesh, each checked first
against the bounds of `rtsceres.scene.mesh_limits` (file size, triangle count).
"""

from __future__ import annotations

import dataclasses
import os
from typing import Optional

import numpy as np

from rtsceres.scene.mesh_limits import check_mesh_file, check_triangles
from rtsceres.scene.textures import Texture, as_texture

__all__ = ["Surface"]


def metres_vector(value, what: str) -> np.ndarray:
    """A finite 3-vector in metres (a copy); ValueError naming `what` otherwise."""
    try:
        v = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{what} must be a 3-vector of numbers (m), got {value!r}") from None
    if v.shape != (3,) or not np.all(np.isfinite(v)):
        raise ValueError(f"{what} must be a finite 3-vector (x, y, z) in metres, got {value!r}")
    return v


def _fraction(value, what: str) -> float:
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{what} must be a number in [0, 1], got {value!r}") from None
    if not 0.0 <= x <= 1.0:
        raise ValueError(f"{what} must lie in [0, 1], got {value!r}")
    return x


_REC601 = np.array([0.299, 0.587, 0.114])


def _albedo(value, what: str):
    """A grey albedo (float) or an RGB one (tuple of 3 floats), each in [0, 1]."""
    if isinstance(value, (tuple, list, np.ndarray)) and np.ndim(value) == 1:
        if len(value) != 3:
            raise ValueError(f"{what} must be a number in [0, 1] or an RGB triple of them, got {value!r}")
        return tuple(_fraction(x, what) for x in value)
    return _fraction(value, what)


def _read_only(a: np.ndarray) -> np.ndarray:
    a.setflags(write=False)
    return a


@dataclasses.dataclass(frozen=True, eq=False)
class Surface:
    """A named triangle mesh with texture coordinates and a material (module docstring)."""

    name: str
    vertices: np.ndarray
    triangles: np.ndarray
    uv: Optional[np.ndarray] = None
    texture: Optional[Texture] = None
    albedo: float = 1.0
    reflectivity: float = 0.5
    #: How the surface was made, for scene files: ("quad", origin, u_edge, v_edge) or
    #: ("file", path); None for a mesh given as arrays.
    source: Optional[tuple] = dataclasses.field(default=None, repr=False)

    def __post_init__(self):
        if not isinstance(self.name, str) or not self.name:
            raise ValueError(f"a surface name must be a non-empty string, got {self.name!r}")
        what = f"surface {self.name!r}"
        v = np.array(self.vertices, dtype=float)
        if v.ndim != 2 or v.shape[1] != 3 or not np.all(np.isfinite(v)):
            raise ValueError(f"{what}: vertices must be finite (V, 3) coordinates (m), got shape {v.shape}")
        tri = np.asarray(self.triangles)
        if tri.ndim != 2 or tri.shape[1] != 3 or (tri.size and not np.issubdtype(tri.dtype, np.integer)):
            raise ValueError(f"{what}: triangles must be integer vertex indices of shape (T, 3), got shape {tri.shape}")
        tri = tri.astype(np.int64)
        if tri.size and (tri.min() < 0 or tri.max() >= len(v)):
            raise ValueError(f"{what}: triangle vertex indices must lie in [0, {len(v)}), got {tri.min()} .. {tri.max()}")
        object.__setattr__(self, "vertices", _read_only(v))
        object.__setattr__(self, "triangles", _read_only(tri))
        if self.uv is not None:
            uv = np.array(self.uv, dtype=float)
            if uv.shape != (len(v), 2) or not np.all(np.isfinite(uv)):
                raise ValueError(f"{what}: uv must be finite texture coordinates of shape ({len(v)}, 2), got {uv.shape}")
            object.__setattr__(self, "uv", _read_only(uv))
        if self.texture is not None:
            if self.uv is None:
                raise ValueError(f"{what}: a texture needs texture coordinates uv (V, 2)")
            object.__setattr__(self, "texture", as_texture(self.texture))
        object.__setattr__(self, "albedo", _albedo(self.albedo, f"{what}: albedo"))
        object.__setattr__(self, "reflectivity", _fraction(self.reflectivity, f"{what}: reflectivity"))

    @classmethod
    def quad(cls, name: str, origin, u_edge, v_edge, *, texture=None, albedo: float = 1.0,
             reflectivity: float = 0.5) -> "Surface":
        """The parallelogram origin + s u_edge + t v_edge, (s, t) in [0, 1]^2 (two triangles)."""
        o = metres_vector(origin, f"surface {name!r}: origin")
        a = metres_vector(u_edge, f"surface {name!r}: u_edge")
        b = metres_vector(v_edge, f"surface {name!r}: v_edge")
        if np.linalg.norm(np.cross(a, b)) <= 1e-12 * np.linalg.norm(a) * np.linalg.norm(b) or not a.any() or not b.any():
            raise ValueError(f"surface {name!r}: u_edge and v_edge must be non-zero and not parallel")
        vertices = np.stack([o, o + a, o + a + b, o + b])
        uv = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
        return cls(name, vertices, np.array([[0, 1, 2], [0, 2, 3]]), uv, texture, albedo, reflectivity,
                   source=("quad", tuple(o.tolist()), tuple(a.tolist()), tuple(b.tolist())))

    @classmethod
    def from_file(cls, name: str, path, *, albedo: float = 1.0, reflectivity: float = 0.5) -> "Surface":
        """A mesh file (OBJ, PLY, STL, glTF, ... : whatever trimesh reads; several meshes are
        concatenated) in the reference frame's metres; needs the ``trimesh`` package. Its size and
        triangle count are bounded (`rtsceres.scene.mesh_limits`), checked before loading."""
        try:
            import trimesh
        except ImportError:
            raise ImportError("loading mesh files needs trimesh: pip install trimesh") from None
        path = os.fspath(path)
        if not os.path.isfile(path):
            raise FileNotFoundError(f"no mesh file {path!r}")
        check_mesh_file(path)  # what reading it may cost, before trimesh reads it
        try:
            mesh = trimesh.load(path, force="mesh", process=False)
        except Exception as exc:  # trimesh raises many kinds; say which file
            raise ValueError(f"could not read the mesh file {path!r}: {exc}") from exc
        check_triangles(path, len(mesh.faces))
        if len(mesh.faces) == 0:
            raise ValueError(f"the mesh file {path!r} holds no triangles")
        return cls(name, np.asarray(mesh.vertices), np.asarray(mesh.faces), albedo=albedo, reflectivity=reflectivity,
                   source=("file", os.path.abspath(path)))

    def texture_coordinates(self, triangle: np.ndarray, barycentric: np.ndarray) -> np.ndarray:
        """(..., 2) texture coordinates at barycentric (b1, b2) (..., 2) on triangles (...)."""
        if self.uv is None:
            raise ValueError(f"surface {self.name!r} has no texture coordinates")
        corners = self.uv[self.triangles[triangle]]          # (..., 3, 2)
        b1, b2 = barycentric[..., 0:1], barycentric[..., 1:2]
        return (1.0 - b1 - b2) * corners[..., 0, :] + b1 * corners[..., 1, :] + b2 * corners[..., 2, :]

    @property
    def channels(self) -> int:
        """3 for a colour surface (an RGB albedo or a colour texture), else 1."""
        colour = isinstance(self.albedo, tuple) or (self.texture is not None and self.texture.channels == 3)
        return 3 if colour else 1

    @property
    def grey_albedo(self) -> float:
        """The albedo as a grey level (Rec. 601 weights of an RGB albedo)."""
        return float(np.dot(self.albedo, _REC601)) if isinstance(self.albedo, tuple) else self.albedo

    @property
    def rgb_albedo(self) -> np.ndarray:
        """The albedo as RGB (3,) (a grey albedo in every channel)."""
        return np.array(self.albedo if isinstance(self.albedo, tuple) else (self.albedo,) * 3)

    def shade(self, triangle: np.ndarray, barycentric: np.ndarray, st: Optional[np.ndarray] = None) -> np.ndarray:
        """Grey level seen at the hits (albedo x texture); `st` (..., 2): their texture coordinates
        if already known (the ray caster interpolates them), else from `texture_coordinates`."""
        if self.texture is None:
            return np.full(np.shape(triangle), self.grey_albedo)
        if st is None:
            st = self.texture_coordinates(triangle, barycentric)
        return self.grey_albedo * self.texture.lookup(st[..., 0], st[..., 1])

    def shade_rgb(self, triangle: np.ndarray, barycentric: np.ndarray, st: Optional[np.ndarray] = None) -> np.ndarray:
        """RGB (..., 3) seen at the hits (albedo x texture, per channel); `st` as for `shade`."""
        if self.texture is None:
            return np.broadcast_to(self.rgb_albedo, np.shape(triangle) + (3,)).copy()
        if st is None:
            st = self.texture_coordinates(triangle, barycentric)
        return self.rgb_albedo * self.texture.lookup_rgb(st[..., 0], st[..., 1])

    def __eq__(self, other):
        if not isinstance(other, Surface):
            return NotImplemented
        same_uv = (self.uv is None and other.uv is None) or (
            self.uv is not None and other.uv is not None and np.array_equal(self.uv, other.uv))
        return (self.name == other.name and np.array_equal(self.vertices, other.vertices)
                and np.array_equal(self.triangles, other.triangles) and same_uv and self.texture == other.texture
                and self.albedo == other.albedo and self.reflectivity == other.reflectivity)

    __hash__ = None

    def __repr__(self):
        return (f"Surface({self.name!r}, {len(self.vertices)} vertices, {len(self.triangles)} triangles, "
                f"texture={self.texture!r}, albedo={self.albedo}, reflectivity={self.reflectivity})")
