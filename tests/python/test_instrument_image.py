"""driver.image: the instrument's camera picture of scene surfaces, checked against the
instrument's own projection of a target (VirtualRTS: its independent numpy kinematics)."""

import numpy as np
import pytest

import rtsceres

#: A 3.5 px square centred on a pixel centre, one ray per pixel: the pixels it covers are symmetric
#: about that pixel (perspective makes the square asymmetric by ~(2 cm / 15 m)^2 x 3.5 px = 6e-6 px,
#: far from any pixel centre), so their centroid is the projection of the target to round-off;
#: a half-pixel convention error or another camera moves it by >= 0.5 px.
CENTROID_TOLERANCE_PX = 1e-6

TARGET = np.array([2.0, 15.0, 2.0])


def scene_with_marker():
    sight = TARGET / np.linalg.norm(TARGET)
    a = np.cross(sight, [0.0, 0.0, 1.0])
    a /= np.linalg.norm(a)
    b = np.cross(sight, a)
    scene = rtsceres.Scene()
    scene.add("P", TARGET)
    scene.add_quad("marker", TARGET - 0.01 * a - 0.01 * b, 0.02 * a, 0.02 * b)
    return scene


@pytest.mark.parametrize("kind", ["virtual", "model"])
def test_the_image_shows_the_marker_where_image_points_puts_the_target(kind):
    virtual = rtsceres.VirtualRTS.preset("plt300", scene=scene_with_marker())
    driver = virtual if kind == "virtual" else rtsceres.ModelRTS(virtual.truth, scene=scene_with_marker())
    aim = virtual.truth.aim_pixel(TARGET, u=400.0, v=700.0)
    driver.turn_to(aim.phi, aim.theta)
    shot = driver.image(samples=1)
    assert shot.image.shape == (960, 1280) and set(np.unique(shot.hit)) == {-1, 0}
    v, u = np.mgrid[0:960, 0:1280]
    w = shot.image
    centroid = np.array([(u * w).sum(), (v * w).sum()]) / w.sum()
    expected = driver.image_points().uv[0]
    assert np.linalg.norm(centroid - expected) < CENTROID_TOLERANCE_PX


def test_image_needs_both_angles_or_neither():
    driver = rtsceres.VirtualRTS.preset("plt300", scene=scene_with_marker())
    with pytest.raises(ValueError, match="both phi and theta"):
        driver.image(phi=0.1)
