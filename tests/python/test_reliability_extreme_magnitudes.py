"""Aiming, projection and back-projection are exact to round-off, or refuse with a clear error,
across the whole float range: a squared distance overflows beyond ~1e154 m and underflows below
~1e-154, and a kernel that squares coordinates would answer far off (an `aim` beyond any real
distance missed its target by 85%) without a word.

The reference is the model's own forward kinematics (`tool_pose`) with the geometry computed in
numpy on scaled vectors (scaling by the largest component cannot overflow)."""

from __future__ import annotations

import numpy as np
import pytest

import rtsceres

# Aiming converges to a few dozen ulp of the pointing (the solver's floor, kResidualFloorUlps = 64
# times eps ~ 1.4e-14 rad); far targets add nothing, as the offsets vanish relative to them.
POINTING_TOLERANCE = 1e-13  # rad
RELATIVE_DISTANCE_TOLERANCE = 1e-13
SCALES = [2.0, 1e3, 1e10, 1e100, 1e153, 1e155, 1e200, 1e250, 1e300, 1e306]


@pytest.fixture(scope="module")
def model():
    return rtsceres.VirtualRTS.preset("plt300").truth


def _unit(v):
    v = np.asarray(v, dtype=float)
    v = v / np.max(np.abs(v))
    return v / np.linalg.norm(v)


def _scaled_norm(v):
    m = np.max(np.abs(v))
    return m * np.linalg.norm(v / m)


@pytest.mark.parametrize("scale", SCALES)
@pytest.mark.parametrize("face", [1, 2])
def test_aim_points_at_the_target_at_every_magnitude(model, scale, face):
    target = scale * _unit([3.0, 4.0, 1.2])
    phi, theta, distance = model.aim(target, face=face)
    T = model.tool_pose("edm", phi, theta)
    origin, ray = T[:3, 3], T[:3, 2]
    to_target = target - origin
    pointing = np.linalg.norm(np.cross(ray, _unit(to_target)))
    assert pointing < POINTING_TOLERANCE, f"misses by {pointing:.3g} rad at {scale:g} m"
    assert abs(distance - _scaled_norm(to_target)) <= RELATIVE_DISTANCE_TOLERANCE * _scaled_norm(to_target)


def test_aim_beyond_the_float_range_is_a_clear_error(model):
    with pytest.raises(ValueError, match="too far"):
        model.aim([1.7e308, 1.7e308, 1.7e308])


@pytest.mark.parametrize("scale", [1e-200, 1e-10])
def test_aim_at_a_target_inside_the_instrument_is_a_clear_error(model, scale):
    with pytest.raises(ValueError, match="inside its offset radius"):
        model.aim(scale * _unit([3.0, 4.0, 1.2]))


@pytest.mark.parametrize("scale", SCALES)
def test_project_gives_the_distance_at_every_magnitude(model, scale):
    phi, theta = 0.7, 1.3
    T = model.tool_pose("cam", phi, theta)
    point = T[:3, 3] + scale * T[:3, 2]  # on the principal ray
    p = model.project(phi, theta, point)
    cam = model.cameras["cam"]
    assert abs(p.distance - scale) <= RELATIVE_DISTANCE_TOLERANCE * scale + 1e-12
    assert abs(p.u - cam.cu) < 1e-6 and abs(p.v - cam.cv) < 1e-6


@pytest.mark.parametrize("u", [1e10, 1e160, 1e300])
def test_backprojecting_a_pixel_far_off_the_image_keeps_the_ray_length(model, u):
    phi, theta = 0.7, 1.3
    centre = model.tool_pose("cam", phi, theta)[:3, 3]
    point = model.backproject(phi, theta, u, 479.5, 1.0)
    assert abs(np.linalg.norm(point - centre) - 1.0) < 1e-12
