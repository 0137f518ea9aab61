"""One world for the in-process instrument too: `measure(name)` and `rtsceres.track` see nothing
through the scene's surfaces, as the GeoCOM server's EDM, ATR and lock do
(tests/python/test_one_world_geocom.py). Where the wall's shadow lies is computed here with numpy
(the line from the instrument to the prism against the wall's rectangle)."""

from __future__ import annotations

import numpy as np
import pytest

import rtsceres
from rtsceres import Scene, VirtualRTS
from rtsceres.instrument.api import TargetHidden

WALL = dict(origin=(-2.0, 10.0, 2.0), u_edge=(4.0, 0.0, 0.0), v_edge=(0.0, 0.0, -4.0))
#: The EDM's origin is within a few mm of the reference frame's origin (the survey preset's
#: offsets), the reading's noise-free distance within that of the geometric one.
OFFSETS = 0.01
#: Samples this close (m at the prism) to the shadow's edge are not judged: the EDM's origin is a
#: few mm off the origin, and the servo reacts within a tick.
EDGE = 0.2


def _scene(wall: bool, prism_at):
    scene = Scene()
    if wall:
        scene.add_quad("wall", **WALL, albedo=0.4)
    scene.add_prism("p", prism_at, 0.063)
    return scene


def _behind_wall(points):
    """(N,) bool: the segment from the origin to each point crosses the wall (y = 10, |x| <= 2, |z| <= 2)."""
    p = np.atleast_2d(points)
    s = 10.0 / p[:, 1]  # the segment reaches y = 10 at s * p
    x, z = s * p[:, 0], s * p[:, 2]
    return (p[:, 1] > 10.0) & (np.abs(x) <= 2.0) & (np.abs(z) <= 2.0)


@pytest.mark.parametrize("wall", [True, False])
def test_measure_sees_nothing_through_a_surface(wall):
    behind, beside = (0.0, 20.0, 0.3), (8.0, 15.0, 0.0)
    assert _behind_wall(np.array([behind, beside])).tolist() == [True, False]
    for where, hidden in ((behind, wall), (beside, False)):
        rts = VirtualRTS.preset("survey", scene=_scene(wall, where))
        if hidden:
            with pytest.raises(TargetHidden, match=r"target 'p' is hidden from the instrument by the scene's "
                                                   r"surface 'wall' \(10\.\d+ m along"):
                rts.measure("p")
        else:
            assert rts.measure("p").slope_distance == pytest.approx(np.linalg.norm(where), abs=OFFSETS)
    # a bare point behind the wall is refused alike
    rts = VirtualRTS.preset("survey", scene=_scene(wall, beside))
    if wall:
        with pytest.raises(TargetHidden, match="the point"):
            rts.measure(np.array(behind))


@pytest.mark.parametrize("wall", [True, False])
def test_the_lock_is_lost_behind_a_wall_and_kept_in_the_open(wall):
    speed = 1.0  # m/s across the line of sight at 20 m: 0.05 rad/s, well within the servo

    def path(t):
        t = np.asarray(t, dtype=float)
        return np.stack(np.broadcast_arrays(-7.0 + speed * t, 20.0, 0.0), axis=-1)

    rts = VirtualRTS.preset("survey", scene=_scene(wall, path))
    stream = rtsceres.track(rts, "p", duration=14.0, rate=10.0)
    xyz = path(stream.t)
    shadow_x = 4.0  # the wall's edge x = +-2 at y = 10, seen from the origin, at y = 20
    before = xyz[:, 0] < -shadow_x - EDGE
    inside = np.abs(xyz[:, 0]) < shadow_x - EDGE
    assert np.array_equal(_behind_wall(xyz)[before | inside], ~before[before | inside])
    assert stream.locked[before].all()
    if wall:
        assert not stream.locked[inside].any() and np.isnan(stream.distance[inside]).all()
    else:
        assert stream.locked.all()
        np.testing.assert_allclose(stream.distance, np.linalg.norm(xyz, axis=1), atol=OFFSETS)
