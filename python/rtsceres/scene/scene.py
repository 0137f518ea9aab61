"""A scene of named measurement targets: the environment node of the paper's simulator scene graph
(Sec. 5, Fig. 13).

Coordinates are in the reference frame of the instrument model (x East, y North, z Up; metres).
A target's ``kind`` says how a real instrument would measure it: ``"prism"`` (a reflector, the
point is the prism centre with the prism constant already applied) or ``"reflectorless"`` (a
surface point). The simulators measure both the same way; the kind is carried along for the
application (e.g. to pick the EDM mode of a real instrument's API).

Moving targets: ``xyz`` may also be a trajectory, positions as a function of the simulator's time
t (s): a callable ``xyz(t) -> (3,)`` (it may also accept an array of N times and return (N, 3),
which is faster for long runs), or a sampled trajectory ``(t, xyz)`` with increasing times (M,)
and positions (M, 3), interpolated linearly and held at its first and last sample outside them.
``target.at(t)`` is the position at time(s) t; ``target.xyz`` is the position at t = 0.

Example::

    scene = Scene()
    scene.add("P1", (10.0, 25.0, 1.2))
    scene.add("wall", (-3.0, 8.0, 2.5), kind="reflectorless")
    driver = rtsceres.VirtualRTS.preset("plt300", scene=scene)
    driver.measure("P1")

Surfaces: beside its point targets a scene holds surfaces (`rtsceres.scene.surfaces.Surface`: triangle
meshes with a texture, an albedo and an EDM reflectivity) that `rtsceres.render` shows and
`rtsceres.scan` measures::

    scene.add_quad("board", origin=(-0.5, 10.0, 2.0), u_edge=(1.0, 0.0, 0.0), v_edge=(0.0, 0.0, -0.8),
                   texture=rtsceres.Checkerboard(10, 8))
    scene.add_mesh_file("statue", "statue.obj", reflectivity=0.8)    # through trimesh

Surface names are unique among the surfaces (targets and surfaces are looked up apart:
``scene[name]`` is a target, ``scene.surface(name)`` a surface).

Prisms (`rtsceres.scene.prisms.Prism`: retro-reflectors of a given aperture and prism constant) are what
a scan measures on its reference point and an image shows as a white disc::

    scene.add_prism("P7", (2.0, 30.0, 1.6), diameter=0.062, constant=0.0231)   # a 360 deg prism

A prism's aperture is also a surface of the same name (``scene.surfaces``: the disc images show;
scans see the exact disc and report the prism's distance), and its reference point the target of
the same name (``scene["P7"]``, kind "prism": what ``measure``, the EDM, the ATR and the lock
use): one object for every sensor. Its centre may be a trajectory like a target's;
``scene.snapshot(t)`` is the scene with every moving prism where it is at time t.

Looks: a point target is a point, not a thing; images draw it only if it has a look
(``scene.add(name, xyz, look="dot")``, `TARGET_LOOKS`).
"""

from __future__ import annotations

import dataclasses
import math
from typing import Callable, Iterable, Iterator, Optional, Tuple, Union

import numpy as np

from rtsceres.scene.prisms import Prism
from rtsceres.scene.surfaces import Surface
from rtsceres.scene.trajectories import Motion, point

__all__ = ["TARGET_KINDS", "TARGET_LOOKS", "Target", "Scene", "UnknownTargetError"]

#: The accepted target kinds.
TARGET_KINDS = ("prism", "reflectorless")


class UnknownTargetError(KeyError, ValueError):
    """A target name the scene does not hold (both a KeyError, for mapping-style lookup, and a
    ValueError, the library's error for bad user input)."""

    def __str__(self) -> str:  # KeyError would repr() the message
        return str(self.args[0]) if self.args else ""


_point = point

#: Looks a point target may have in camera images: "dot", a 3 x 3 white dot where it is seen (a
#: point target has no surface of its own; prisms are seen as their apertures).
TARGET_LOOKS = ("dot",)


@dataclasses.dataclass(frozen=True)
class Target:
    """One named target: ``xyz`` (read-only (3,) array, reference frame, m; for a moving target
    its position at t = 0), ``kind``, and for a moving target its ``trajectory`` (the callable or
    the (t, xyz) samples). ``at(t)`` gives the position at any time(s). ``look``: how camera
    images show it (None: not at all, a point has no surface; "dot": `TARGET_LOOKS`). The target
    of a prism (`Scene.add_prism`) is its reference point; images show its aperture."""

    name: str
    xyz: Union[np.ndarray, Callable, Tuple]
    kind: str = "prism"
    trajectory: Union[None, Callable, Tuple[np.ndarray, np.ndarray]] = dataclasses.field(default=None, init=False)
    look: Optional[str] = None

    def __post_init__(self):
        if not isinstance(self.name, str) or not self.name:
            raise ValueError(f"a target name must be a non-empty string, got {self.name!r}")
        motion = Motion(self.xyz, f"target {self.name!r}")  # the position over time, shared with prisms
        object.__setattr__(self, "_motion", motion)
        object.__setattr__(self, "trajectory", motion.trajectory)
        object.__setattr__(self, "xyz", motion.xyz)
        if self.kind not in TARGET_KINDS:
            raise ValueError(
                f"target {self.name!r}: kind must be one of {', '.join(map(repr, TARGET_KINDS))}, got {self.kind!r}"
            )
        if self.look is not None and self.look not in TARGET_LOOKS:
            raise ValueError(f"target {self.name!r}: look must be None or one of "
                             f"{', '.join(map(repr, TARGET_LOOKS))}, got {self.look!r}")

    @property
    def moving(self) -> bool:
        return self.trajectory is not None

    def at(self, t) -> np.ndarray:
        """The position (m) at time `t` (s): (3,) for a number, (N, 3) for N times."""
        return self._motion.at(t)

    def __eq__(self, other) -> bool:
        if not isinstance(other, Target):
            return NotImplemented
        return self.name == other.name and self.kind == other.kind and self.look == other.look \
            and self._motion.same_as(other._motion)

    def __hash__(self) -> int:
        return hash((self.name, self.kind, tuple(self.xyz.tolist())))


class Scene:
    """Named targets in insertion order: ``add``, ``remove``, ``scene[name]``, ``name in scene``,
    ``len(scene)``, iteration over `Target` objects, and the arrays ``names``, ``coordinates``
    ((N, 3), reference frame) and ``kinds``."""

    def __init__(self, targets: Iterable[Union[Target, Tuple]] = ()):
        self._targets: dict = {}
        self._surfaces: dict = {}
        self._prisms: dict = {}
        self._ray_scene = None
        self._occluders = None
        for t in targets:
            if isinstance(t, Target):
                self._insert(t)
            else:
                self.add(*t)

    # -- building -----------------------------------------------------------------------------

    def add(self, name: str, xyz, kind: str = "prism", *, look: Optional[str] = None) -> Target:
        """Add target `name` at `xyz` (m, reference frame), or on a trajectory (a callable of t or
        samples (t, xyz), module docstring); names are unique. `look`: how images show the point
        (None: not at all; "dot")."""
        return self._insert(Target(name, xyz, kind, look))

    def _insert(self, target: Target) -> Target:
        if target.name in self._targets:
            raise ValueError(f"the scene already has a target {target.name!r}; remove it first or pick another name")
        self._targets[target.name] = target
        return target

    def remove(self, name: str) -> Target:
        """Remove and return target `name` (the target of a prism: the prism too)."""
        target = self[name]
        if name in self._prisms:
            self.remove_prism(name)
            return target
        del self._targets[name]
        return target

    @classmethod
    def from_points(cls, points, *, names: Optional[Iterable[str]] = None, kind: str = "prism",
                    prefix: str = "T") -> "Scene":
        """A scene of the (N, 3) `points`, named `names` or prefix + index (T0, T1, ...)."""
        pts = np.asarray(points, dtype=float)
        if pts.ndim != 2 or pts.shape[1] != 3:
            raise ValueError(f"points must have shape (N, 3), got {pts.shape}")
        labels = [f"{prefix}{i}" for i in range(len(pts))] if names is None else list(names)
        if len(labels) != len(pts):
            raise ValueError(f"got {len(labels)} names for {len(pts)} points")
        scene = cls()
        for name, p in zip(labels, pts):
            scene.add(name, p, kind)
        return scene

    @classmethod
    def random(cls, seed: int, n: int = 20, *, centre=(0.0, 0.0, 0.0), distance: Tuple[float, float] = (0.5, 2000.0),
               zenith: Tuple[float, float] = (math.radians(30.0), math.radians(135.0)), kind: str = "prism",
               prefix: str = "T") -> "Scene":
        """`n` targets around `centre`: Hz uniform, zenith angle uniform in `zenith` (rad; the default
        keeps out of the critical regions of Sec. 5), distance log-uniform in `distance` (m)."""
        lo, hi = (float(x) for x in distance)
        zlo, zhi = (float(x) for x in zenith)
        if not (0 < lo <= hi and math.isfinite(hi)):
            raise ValueError(f"distance must be (low, high) with 0 < low <= high metres, got {distance!r}")
        if not (0 <= zlo <= zhi <= math.pi):
            raise ValueError(f"zenith must be (low, high) within [0, pi] rad, got {zenith!r}")
        c = _point(centre, "centre")
        rng = np.random.default_rng(seed)
        hz = rng.uniform(0.0, 2 * math.pi, n)
        v = rng.uniform(zlo, zhi, n)
        r = lo * (hi / lo) ** rng.uniform(0.0, 1.0, n)
        xyz = c + r[:, None] * np.stack([np.sin(hz) * np.sin(v), np.cos(hz) * np.sin(v), np.cos(v)], axis=-1)
        return cls.from_points(xyz, kind=kind, prefix=prefix)

    # -- surfaces -----------------------------------------------------------------------------

    def add_surface(self, surface: Surface) -> Surface:
        """Add a `Surface`; names are unique among the surfaces."""
        if not isinstance(surface, Surface):
            raise TypeError(f"add_surface takes a rtsceres.Surface, got {type(surface).__name__}")
        if surface.name in self._surfaces:
            raise ValueError(f"the scene already has a surface {surface.name!r}; remove it first or pick another name")
        self._surfaces[surface.name] = surface
        self._changed()
        return surface

    def add_quad(self, name: str, origin, u_edge, v_edge, *, texture=None, albedo: float = 1.0,
                 reflectivity: float = 0.5) -> Surface:
        """Add the parallelogram origin + s u_edge + t v_edge, (s, t) in [0, 1]^2 (m), with the
        texture's top-left corner at origin (`Surface.quad`)."""
        return self.add_surface(Surface.quad(name, origin, u_edge, v_edge, texture=texture, albedo=albedo,
                                             reflectivity=reflectivity))

    def add_mesh(self, name: str, vertices, triangles, *, uv=None, texture=None, albedo: float = 1.0,
                 reflectivity: float = 0.5) -> Surface:
        """Add a triangle mesh: vertices (V, 3) m, triangles (T, 3) indices, optional uv (V, 2)."""
        return self.add_surface(Surface(name, vertices, triangles, uv, texture, albedo, reflectivity))

    def add_mesh_file(self, name: str, path, *, albedo: float = 1.0, reflectivity: float = 0.5) -> Surface:
        """Add a mesh file (OBJ, OFF, PLY, STL, GLB or glTF through trimesh; coordinates in metres),
        its size and triangle count checked first (`rtsceres.scene.mesh_limits`)."""
        return self.add_surface(Surface.from_file(name, path, albedo=albedo, reflectivity=reflectivity))

    def remove_surface(self, name: str) -> Surface:
        """Remove and return surface `name`."""
        surface = self.surface(name)
        if name in self._prisms:
            raise ValueError(f"surface {name!r} is the aperture of prism {name!r}; remove it with remove_prism")
        del self._surfaces[name]
        self._changed()
        return surface

    def surface(self, name: str) -> Surface:
        try:
            return self._surfaces[name]
        except (KeyError, TypeError):
            known = ", ".join(map(repr, self._surfaces)) or "(none)"
            raise UnknownTargetError(f"the scene has no surface {name!r}; it has: {known}") from None

    @property
    def surfaces(self) -> Tuple[Surface, ...]:
        """The surfaces in insertion order, then the prisms' apertures in theirs (so a scene file
        gives them back in the same order); surface i is hit id i of `render` and `scan`."""
        return (tuple(v for k, v in self._surfaces.items() if k not in self._prisms)
                + tuple(self._surfaces[k] for k in self._prisms))

    # -- prisms -------------------------------------------------------------------------------

    def add_prism(self, name: str, centre, diameter: float, *, constant: float = 0.0,
                  facing=(0.0, 0.0, 0.0)) -> Prism:
        """Add a prism (`rtsceres.scene.prisms`): reference point `centre` (m; or a trajectory, a
        callable of t or samples (t, xyz)), aperture `diameter` (m), prism `constant` (m, Leica's
        convention: 0 circular, +0.0231 a 360 deg prism), its aperture facing the point `facing`.

        One object for every sensor: the prism is also the scene target `name` of kind "prism"
        (its reference point: ``scene[name]``, what the EDM, the ATR, the lock and ``measure``
        use) and its disc the surface `name` (what images and scans see). A point target `name`
        of kind "prism" already at the same position (the same samples, the same callable) is
        that prism declared twice: it becomes the prism."""
        if isinstance(name, str) and name in self._surfaces:
            raise ValueError(f"the scene already has a surface {name!r}; a prism's aperture is a surface of its "
                             "name: pick another name")
        prism = Prism(name, centre, diameter, constant, facing)
        target = Target(name, prism.trajectory if prism.moving else prism.centre, "prism")
        existing = self._targets.get(name)
        if existing is not None and not (existing.kind == "prism" and existing.look is None
                                         and existing == target):
            raise ValueError(
                f"the scene already has a target {name!r} ({existing.kind} at {existing.xyz.tolist()}); a prism is "
                "a target itself (its reference point): remove the point target or pick another name")
        self.add_surface(prism.disc())
        self._prisms[name] = prism
        self._targets[name] = target   # in the point target's place if it was declared twice
        return prism

    def remove_prism(self, name: str) -> Prism:
        """Remove and return prism `name` (its target and its aperture surface too)."""
        prism = self.prism(name)
        del self._prisms[name]
        del self._surfaces[name]
        self._targets.pop(name, None)
        self._changed()
        return prism

    def is_prism(self, name) -> bool:
        """Whether target `name` is a prism's reference point (not a bare point target)."""
        return isinstance(name, str) and name in self._prisms

    def prism(self, name: str) -> Prism:
        try:
            return self._prisms[name]
        except (KeyError, TypeError):
            known = ", ".join(map(repr, self._prisms)) or "(none)"
            raise UnknownTargetError(f"the scene has no prism {name!r}; it has: {known}") from None

    @property
    def prisms(self) -> Tuple[Prism, ...]:
        """The prisms in insertion order."""
        return tuple(self._prisms.values())

    @property
    def occluders(self) -> Tuple[Surface, ...]:
        """The surfaces without the prisms' apertures, in insertion order: what can stand between
        a sensor and a target (the EDM and the ATR see the prisms' exact apertures themselves)."""
        return tuple(v for k, v in self._surfaces.items() if k not in self._prisms)

    def ray_scene(self):
        """The surfaces as a `rtsceres._core.RayScene` (built once, rebuilt after a change)."""
        if self._ray_scene is None:
            from rtsceres import _core

            self._ray_scene = _core.RayScene([(s.vertices, s.triangles, s.uv) for s in self.surfaces])
        return self._ray_scene

    def occluder_ray_scene(self):
        """`occluders` as a `rtsceres._core.RayScene` (built once, rebuilt after a change); mesh i
        is ``occluders[i]``."""
        if self._occluders is None:
            from rtsceres import _core

            self._occluders = _core.RayScene([(s.vertices, s.triangles, s.uv) for s in self.occluders])
        return self._occluders

    def _changed(self) -> None:
        self._ray_scene = None
        self._occluders = None

    @property
    def moving(self) -> bool:
        """Whether anything in the scene moves (a target or a prism on a trajectory)."""
        return any(t.moving for t in self._targets.values())

    def snapshot(self, t: float) -> "Scene":
        """The scene as it is at time `t` (s): every moving prism standing where it is then, its
        aperture there (what an image taken at `t` shows); the scene itself if no prism moves.
        Moving point targets keep their trajectories (``coordinates_at(t)`` gives them)."""
        t = float(t)
        if not np.isfinite(t):
            raise ValueError(f"t must be a finite time (s), got {t!r}")
        moving = [p for p in self._prisms.values() if p.moving]
        if not moving:
            return self
        scene = self.copy()
        for prism in moving:
            still = prism.at_time(t)
            scene._prisms[prism.name] = still
            scene._surfaces[prism.name] = still.disc()
            scene._targets[prism.name] = Target(prism.name, still.centre, "prism")
        scene._occluders = self._occluders   # the same surfaces: share the built caster
        return scene

    # -- lookup -------------------------------------------------------------------------------

    def __getitem__(self, name: str) -> Target:
        try:
            return self._targets[name]
        except (KeyError, TypeError):
            known = ", ".join(map(repr, self._targets)) or "(none)"
            raise UnknownTargetError(f"the scene has no target {name!r}; it has: {known}") from None

    def __contains__(self, name) -> bool:
        return isinstance(name, str) and name in self._targets

    def __iter__(self) -> Iterator[Target]:
        return iter(list(self._targets.values()))

    def __len__(self) -> int:
        return len(self._targets)

    @property
    def names(self) -> Tuple[str, ...]:
        return tuple(self._targets)

    @property
    def coordinates(self) -> np.ndarray:
        """(N, 3) reference-frame coordinates (a copy), in insertion order."""
        if not self._targets:
            return np.zeros((0, 3))
        return np.array([t.xyz for t in self._targets.values()])

    @property
    def kinds(self) -> Tuple[str, ...]:
        return tuple(t.kind for t in self._targets.values())

    def coordinates_at(self, t: float) -> np.ndarray:
        """(N, 3) positions of the targets at time `t` (s), moving ones where their trajectories are."""
        if not self._targets:
            return np.zeros((0, 3))
        return np.array([x.at(float(t)) if x.moving else x.xyz for x in self._targets.values()])

    def resolve(self, target, t: float = 0.0) -> Tuple[Optional[str], np.ndarray]:
        """(name, xyz at time `t`) of a target name in this scene or a `Target`, or (None, xyz) of a
        3-vector point."""
        if isinstance(target, str):
            target = self[target]
        if isinstance(target, Target):
            return target.name, (target.at(float(t)) if target.moving else target.xyz)
        return None, _point(target, "target")

    # -- misc ---------------------------------------------------------------------------------

    def copy(self) -> "Scene":
        scene = Scene(self)
        for surface in self._surfaces.values():  # immutable: shared
            scene._surfaces[surface.name] = surface
        scene._prisms = dict(self._prisms)
        return scene

    def __copy__(self) -> "Scene":
        return self.copy()

    def __deepcopy__(self, memo) -> "Scene":
        return self.copy()

    def __eq__(self, other) -> bool:
        if not isinstance(other, Scene):
            return NotImplemented
        # targets by name: a scene file lists the prisms (which are targets) apart from the point targets
        return self._targets == other._targets and self.surfaces == other.surfaces and self.prisms == other.prisms

    def __repr__(self) -> str:
        shown = ", ".join(f"{t.name}({t.kind})" for t in list(self)[:5])
        more = f", ... ({len(self)} targets)" if len(self) > 5 else ""
        surfaces = [s.name for s in self.surfaces if s.name not in self._prisms]
        surfaces = f", surfaces={surfaces}" if surfaces else ""
        prisms = f", prisms={list(self._prisms)}" if self._prisms else ""
        return f"Scene([{shown}{more}]{surfaces}{prisms})"
