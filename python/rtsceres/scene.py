"""A scene of named measurement targets: the environment node of the paper's simulator scene graph
(Sec. 5, Fig. 13).

Coordinates are in the reference frame of the instrument model (x East, y North, z Up; metres).
A target's ``kind`` says how a real instrument would measure it: ``"prism"`` (a reflector, the
point is the prism centre with the prism constant already applied) or ``"reflectorless"`` (a
surface point). The simulators measure both the same way; the kind is carried along for the
application (e.g. to pick the EDM mode of a real instrument's API).

Example::

    scene = Scene()
    scene.add("P1", (10.0, 25.0, 1.2))
    scene.add("wall", (-3.0, 8.0, 2.5), kind="reflectorless")
    driver = rtsceres.VirtualRTS.preset("plt300", scene=scene)
    driver.measure("P1")
"""

from __future__ import annotations

import dataclasses
import math
from typing import Iterable, Iterator, Optional, Tuple, Union

import numpy as np

__all__ = ["TARGET_KINDS", "Target", "Scene", "UnknownTargetError"]

#: The accepted target kinds.
TARGET_KINDS = ("prism", "reflectorless")


class UnknownTargetError(KeyError, ValueError):
    """A target name the scene does not hold (both a KeyError, for mapping-style lookup, and a
    ValueError, the library's error for bad user input)."""

    def __str__(self) -> str:  # KeyError would repr() the message
        return str(self.args[0]) if self.args else ""


def _point(value, what: str) -> np.ndarray:
    try:
        p = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{what} must be a 3-vector of numbers (metres), got {value!r}") from None
    if p.shape != (3,):
        raise ValueError(f"{what} must be a 3-vector (x, y, z) in metres, got shape {p.shape}")
    if not np.all(np.isfinite(p)):
        raise ValueError(f"{what} contains NaN or Inf: {p.tolist()}")
    p.setflags(write=False)
    return p


@dataclasses.dataclass(frozen=True)
class Target:
    """One named target: ``xyz`` (read-only (3,) array, reference frame, m) and ``kind``."""

    name: str
    xyz: np.ndarray
    kind: str = "prism"

    def __post_init__(self):
        if not isinstance(self.name, str) or not self.name:
            raise ValueError(f"a target name must be a non-empty string, got {self.name!r}")
        object.__setattr__(self, "xyz", _point(self.xyz, f"target {self.name!r}"))
        if self.kind not in TARGET_KINDS:
            raise ValueError(
                f"target {self.name!r}: kind must be one of {', '.join(map(repr, TARGET_KINDS))}, got {self.kind!r}"
            )

    def __eq__(self, other) -> bool:
        if not isinstance(other, Target):
            return NotImplemented
        return self.name == other.name and self.kind == other.kind and bool(np.array_equal(self.xyz, other.xyz))

    def __hash__(self) -> int:
        return hash((self.name, self.kind, tuple(self.xyz.tolist())))


class Scene:
    """Named targets in insertion order: ``add``, ``remove``, ``scene[name]``, ``name in scene``,
    ``len(scene)``, iteration over `Target` objects, and the arrays ``names``, ``coordinates``
    ((N, 3), reference frame) and ``kinds``."""

    def __init__(self, targets: Iterable[Union[Target, Tuple]] = ()):
        self._targets: dict = {}
        for t in targets:
            if isinstance(t, Target):
                self._insert(t)
            else:
                self.add(*t)

    # -- building -----------------------------------------------------------------------------

    def add(self, name: str, xyz, kind: str = "prism") -> Target:
        """Add target `name` at `xyz` (m, reference frame); names are unique."""
        return self._insert(Target(name, xyz, kind))

    def _insert(self, target: Target) -> Target:
        if target.name in self._targets:
            raise ValueError(f"the scene already has a target {target.name!r}; remove it first or pick another name")
        self._targets[target.name] = target
        return target

    def remove(self, name: str) -> Target:
        """Remove and return target `name`."""
        target = self[name]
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

    def resolve(self, target) -> Tuple[Optional[str], np.ndarray]:
        """(name, xyz) of a target name in this scene, or (None, xyz) of a 3-vector point."""
        if isinstance(target, str):
            t = self[target]
            return t.name, t.xyz
        if isinstance(target, Target):
            return target.name, target.xyz
        return None, _point(target, "target")

    # -- misc ---------------------------------------------------------------------------------

    def copy(self) -> "Scene":
        return Scene(self)

    def __copy__(self) -> "Scene":
        return self.copy()

    def __deepcopy__(self, memo) -> "Scene":
        return self.copy()

    def __eq__(self, other) -> bool:
        if not isinstance(other, Scene):
            return NotImplemented
        return list(self) == list(other)

    def __repr__(self) -> str:
        shown = ", ".join(f"{t.name}({t.kind})" for t in list(self)[:5])
        more = f", ... ({len(self)} targets)" if len(self) > 5 else ""
        return f"Scene([{shown}{more}])"
