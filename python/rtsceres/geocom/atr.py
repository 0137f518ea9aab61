"""The ATR (automatic target recognition) of a served instrument: which prisms it sees.

The ATR looks for prisms, not names: the scene's prisms (`rtsceres.scene.prisms.Prism`, static or
on a trajectory, any constant and aperture) and its point targets of kind "prism" (prisms
without a modelled aperture). It sees one at time t when

- it lies within `ATR_RANGE` of the EDM origin O,
- nothing stands between O and it (`rtsceres.scene.beam.line_of_sight`: the scene's surfaces),
- a prism's aperture faces O (a corner cube returns nothing from behind);

and it finds, among those it sees, the one nearest the line of sight whose aimed controls (the
model's own ``aim`` in the current face) lie within the window (ATR: `ATR_HALF_FIELD` in Hz and
V; a search: half the given width and height). The lock (`rtsceres.geocom.motion`) asks `sees`
at every servo tick, so a prism that passes behind a wall is lost from view as in the field.
"""

from __future__ import annotations

import math
from typing import List, Optional, Tuple

import numpy as np

from rtsceres.geocom.angles import wrap_pm
from rtsceres.scene.beam import line_of_sight

__all__ = ["ATR_HALF_FIELD", "ATR_RANGE", "prism_names", "sees", "find", "seen_prisms"]

#: Half the ATR field of view (rad), in Hz and in V: about 0.75 degrees, as on current instruments.
ATR_HALF_FIELD = math.radians(0.75)
#: The ATR's range (m): of the order current instruments quote for a round prism (1000 m).
ATR_RANGE = 1000.0


def prism_names(scene) -> List[str]:
    """The names of the scene's targets the ATR looks for: prisms and point targets of kind prism."""
    return [t.name for t in scene if t.kind == "prism"]


def sees(scene, name: str, origin: np.ndarray, xyz: np.ndarray) -> np.ndarray:
    """(N,) bool: the ATR at `origin` (3,) sees target `name` at the positions `xyz` (N, 3)."""
    xyz = np.asarray(xyz, dtype=float).reshape(-1, 3)
    r = xyz - origin
    ok = np.linalg.norm(r, axis=-1) <= ATR_RANGE
    if scene.is_prism(name):
        prism = scene.prism(name)
        if not prism.moving:   # a moving prism's aperture turns to face `facing`: per position
            ok &= (-r) @ prism.normal > 0.0
        else:
            n = prism.facing - xyz
            ok &= np.einsum("ij,ij->i", -r, n) > 0.0
    if ok.any():
        ok[ok] = line_of_sight(scene, origin, xyz[ok])
    return ok


def find(s, half_hz: float, half_v: float) -> Optional[Tuple[float, float, str]]:
    """(phi, theta, name) of the prism the ATR of the `ServedInstrument` s finds in the window
    (module docstring) at the instrument's time, or None."""
    best = None
    face = s.face
    O, z = s._ray(s.phi, s.theta)
    reach = math.hypot(half_hz, half_v) + 0.1
    now = s._motion.time.now
    for name in prism_names(s.scene):
        xyz = s.scene[name].at(now)
        r = xyz - O
        n = float(np.linalg.norm(r))
        if n == 0.0 or math.acos(max(-1.0, min(1.0, float(r @ z) / n))) > reach:
            continue  # far outside the window: not worth an aim
        try:
            phi, theta, _ = s._model.aim(np.asarray(xyz, dtype=float), tool=s._edm, face=face)
        except ValueError:
            continue
        dh, dv = wrap_pm(float(phi) - s.phi), float(theta) - s.theta
        if abs(dh) <= half_hz and abs(dv) <= half_v and sees(s.scene, name, O, xyz[None])[0]:
            score = math.hypot(dh, dv)
            if best is None or score < best[0]:
                best = (score, float(phi), float(theta), name)
    return None if best is None else best[1:]


def seen_prisms(s, max_range: float = ATR_RANGE) -> List[Tuple[float, float, str, float]]:
    """(phi, theta, name, distance) of every prism the ATR of the `ServedInstrument` s sees at the
    instrument's time in any direction (aimed in the current face) within `max_range` of the EDM
    origin: what a search that turns the instrument (PowerSearch, `rtsceres.geocom.rpc_search`)
    can find."""
    out = []
    face = s.face
    O, _ = s._ray(s.phi, s.theta)
    now = s._motion.time.now
    for name in prism_names(s.scene):
        xyz = np.asarray(s.scene[name].at(now), dtype=float)
        d = float(np.linalg.norm(xyz - O))
        if d == 0.0 or d > min(max_range, ATR_RANGE):
            continue
        try:
            phi, theta, _ = s._model.aim(xyz, tool=s._edm, face=face)
        except ValueError:
            continue
        if sees(s.scene, name, O, xyz[None])[0]:
            out.append((float(phi), float(theta), name, d))
    return out
