"""Lambertian lighting of rendered images against the closed forms on a plane: the cosine of the
angle of incidence of the sun, of a light at the camera, and the inverse-square falloff."""

import math

import numpy as np
import pytest

import rtsceres

#: Products and sums of a few numbers <= 1 and one dot product of unit vectors built two ways (the
#: caster's triangle normal and numpy's cross product): a few ulps of 1.
LIGHT_TOL = 1e-12

ALBEDO = 0.7


@pytest.fixture(scope="module")
def model():
    return rtsceres.VirtualRTS.preset("plt300").truth


@pytest.fixture(scope="module")
def wall(model):
    """A grey wall 12 m north, turned 25 deg about the vertical and leaning back 10 deg, filling
    a 160 x 120 image; its unit normal on the instrument's side."""
    yaw, lean = math.radians(25.0), math.radians(10.0)
    right = np.array([math.cos(yaw), -math.sin(yaw), 0.0])
    facing = np.array([math.sin(yaw), math.cos(yaw), 0.0])
    up = math.cos(lean) * np.array([0.0, 0.0, 1.0]) - math.sin(lean) * facing
    centre = np.array([0.0, 12.0, 1.6])
    scene = rtsceres.Scene()
    scene.add_quad("wall", centre - 30 * right + 30 * up, 60 * right, -60 * up, albedo=ALBEDO)
    normal = np.cross(right, up)
    if normal @ (np.zeros(3) - centre) < 0:    # the side the instrument (near the origin) sees
        normal = -normal
    aim = model.aim_pixel(centre)
    return scene, centre, normal, aim


def lit(model, wall, lighting, **kw):
    scene, _, _, aim = wall
    return rtsceres.render(model, aim.phi, aim.theta, scene, size=(160, 120), lighting=lighting, **kw)


@pytest.mark.parametrize("azimuth, elevation", [(135.0, 40.0), (200.0, 10.0), (10.0, 60.0), (0.0, -30.0)])
def test_the_sun_lights_a_plane_with_the_cosine_of_incidence(model, wall, azimuth, elevation):
    _, _, normal, _ = wall
    az, el = math.radians(azimuth), math.radians(elevation)
    lighting = rtsceres.Lighting.from_sun(az, el, sun=0.75, ambient=0.1)
    s = np.array([math.sin(az) * math.cos(el), math.cos(az) * math.cos(el), math.sin(el)])
    expected = ALBEDO * (0.1 + 0.75 * max(0.0, float(normal @ s)))
    result = lit(model, wall, lighting)
    assert np.all(result.hit == 0)
    np.testing.assert_allclose(result.image, expected, rtol=0, atol=LIGHT_TOL)


def test_a_sun_behind_the_wall_leaves_the_ambient_only(model, wall):
    _, _, normal, _ = wall
    result = lit(model, wall, rtsceres.Lighting(ambient=0.3, sun=0.9, sun_direction=tuple(-normal)))
    np.testing.assert_allclose(result.image, ALBEDO * 0.3, rtol=0, atol=LIGHT_TOL)


@pytest.mark.parametrize("reference", [None, 9.0])
def test_the_headlight_follows_the_cosine_of_each_view_ray_and_the_inverse_square(model, wall, reference):
    scene, centre, normal, aim = wall
    lighting = rtsceres.Lighting(ambient=0.05, sun=0.0, headlight=0.6, headlight_distance=reference)
    result = lit(model, wall, lighting)
    v, u = np.mgrid[0:120, 0:160].astype(float)
    eye = model.backproject(aim.phi, aim.theta, 0.0, 0.0, 0.0)
    ray = model.backproject(aim.phi, aim.theta, u, v, 1.0) - eye
    cosine = np.abs(ray @ normal)                                # |n . r|, r unit
    distance = ((centre - eye) @ normal) / (ray @ normal)        # ray-plane closed form
    falloff = 1.0 if reference is None else (reference / distance) ** 2
    expected = ALBEDO * (0.05 + 0.6 * cosine * falloff)
    assert np.ptp(expected) > 0.01                               # the test sees the variation
    np.testing.assert_allclose(result.image, expected, rtol=0, atol=LIGHT_TOL)


def test_unlit_is_the_default_and_the_background_is_not_lit(model, wall):
    scene, centre, _, _ = wall
    v = scene.surface("wall").vertices
    aim = model.aim_pixel((v[1] + v[2]) / 2, u=80.0, v=60.0)      # the wall's edge mid-image
    plain = rtsceres.render(model, aim.phi, aim.theta, scene, size=(160, 120), background=0.4)
    assert (plain.hit == 0).any() and (plain.hit == -1).any()
    np.testing.assert_array_equal(plain.image[plain.hit == 0], ALBEDO)
    white = rtsceres.Lighting(ambient=1.0, sun=0.0)
    same = rtsceres.render(model, aim.phi, aim.theta, scene, size=(160, 120), background=0.4, lighting=white)
    np.testing.assert_array_equal(same.image, plain.image)
    dim = rtsceres.Lighting(ambient=0.5, sun=0.0)
    half = rtsceres.render(model, aim.phi, aim.theta, scene, size=(160, 120), background=0.4, lighting=dim)
    np.testing.assert_array_equal(half.image[plain.hit == -1], 0.4)
    np.testing.assert_allclose(half.image[plain.hit == 0], 0.5 * ALBEDO, rtol=0, atol=LIGHT_TOL)


def test_from_sun_points_east_north_and_up():
    east = rtsceres.Lighting.from_sun(math.pi / 2, 0.0).sun_direction
    np.testing.assert_allclose(east, (1.0, 0.0, 0.0), atol=1e-16)
    up = rtsceres.Lighting.from_sun(1.0, math.pi / 2).sun_direction
    np.testing.assert_allclose(up, (0.0, 0.0, 1.0), atol=1e-16)
    np.testing.assert_allclose(rtsceres.Lighting(sun_direction=(0, 3.0, 0)).sun_direction, (0, 1, 0))


def test_bad_lighting_says_what_is_wrong(model, wall):
    with pytest.raises(ValueError, match="ambient"):
        rtsceres.Lighting(ambient=-0.1)
    with pytest.raises(ValueError, match="sun_direction"):
        rtsceres.Lighting(sun_direction=(0, 0, 0))
    with pytest.raises(ValueError, match="headlight_distance"):
        rtsceres.Lighting(headlight=1.0, headlight_distance=0.0)
    with pytest.raises(ValueError, match="elevation"):
        rtsceres.Lighting.from_sun(0.0, float("nan"))
    with pytest.raises(TypeError, match="lighting"):
        lit(model, wall, "sunny")
