"""The rays `render` casts are the model's own camera: checked against ``model.backproject`` (the
calibrated camera, lens distortion and encoder errors included) and the ray-plane closed form."""

import numpy as np
import pytest

import rtsceres
from rtsceres.scene.ray_casting import cast, cast_camera

#: Hit points at 5-15 m from two constructions of the same ray (the C++ camera's rotation times
#: the camera ray, and backproject(1) - backproject(0)): a few ulps of 15 m (3e-15 m) times the
#: ~20 operations of the chain, the undistortion and the refinement; the single-precision
#: traversal alone would err by ~1e-6 m.
RAY_TOL_M = 1e-11
#: The cosine to the principal axis from the same two constructions (unit vectors).
COSINE_TOL = 1e-13


@pytest.fixture(scope="module")
def model():
    m = rtsceres.VirtualRTS.preset("plt300").truth
    cam = rtsceres.CameraIntrinsics(fu=820.0, fv=800.0, cu=317.3, cv=243.8, skew=1.5, width=64, height=48)
    cam.distortion = [-0.12, 0.03, 4e-4, -3e-4, -0.005]     # strong barrel: undistortion matters
    m.cameras = {"cam": cam}
    m.encoders = [rtsceres.EncoderError([rtsceres.EncoderHarmonic(1, 2e-5, -1e-5)]),
                  rtsceres.EncoderError([rtsceres.EncoderHarmonic(2, -1e-5, 3e-5)])]
    return m


def oblique_wall(model, phi, theta):
    """A wall 10 m ahead, turned 40 deg about the camera's vertical: fills the image obliquely."""
    pose = model.tool_pose("cam", phi, theta)
    x, y, z = pose[:3, 0], pose[:3, 1], pose[:3, 2]
    a = 30.0 * (np.cos(0.7) * x + np.sin(0.7) * z)
    b = 20.0 * y
    origin = pose[:3, 3] + 10.0 * z - a / 2 - b / 2
    scene = rtsceres.Scene()
    scene.add_quad("wall", origin, a, b)
    return scene, origin, np.cross(a, b) / np.linalg.norm(np.cross(a, b))


@pytest.mark.parametrize("offset", [(0.0, 0.0), (0.3, -0.45)])
def test_camera_rays_are_backproject_rays(model, offset):
    phi, theta = 0.4, 1.45
    scene, origin, normal = oblique_wall(model, phi, theta)
    hits, axial = cast_camera(scene, model, phi, theta, "cam", (64, 48), offset)
    assert np.all(hits.hit == 0)
    v, u = np.mgrid[0:48, 0:64].astype(float)
    u, v = u + offset[0], v + offset[1]
    centre = model.backproject(phi, theta, 0.0, 0.0, 0.0)
    ray = model.backproject(phi, theta, u, v, 1.0) - centre
    # the ray-plane distance along backproject's ray (closed form) is the caster's distance ...
    expected = ((origin - centre) @ normal) / (ray @ normal)
    np.testing.assert_allclose(hits.distance, expected, rtol=0, atol=RAY_TOL_M)
    # ... and backproject's point at that distance is where the caster's texture coordinates put it
    st = hits.texture
    wall = scene.surface("wall")
    a, b = wall.vertices[1] - wall.vertices[0], wall.vertices[3] - wall.vertices[0]
    on_wall = origin + st[..., :1] * a + st[..., 1:] * b
    np.testing.assert_allclose(on_wall, model.backproject(phi, theta, u, v, hits.distance), rtol=0, atol=RAY_TOL_M)
    axis = model.tool_pose("cam", phi, theta)[:3, 2]
    np.testing.assert_allclose(axial, ray @ axis, rtol=0, atol=COSINE_TOL)
    # the same hits as casting backproject's rays given from Python
    given = cast(scene, centre, ray)
    np.testing.assert_array_equal(given.triangle, hits.triangle)
    np.testing.assert_allclose(given.cosine, hits.cosine, rtol=0, atol=COSINE_TOL)


def test_camera_rays_say_what_is_wrong(model):
    scene, _, _ = oblique_wall(model, 0.4, 1.45)
    with pytest.raises(ValueError, match="size"):
        cast_camera(scene, model, 0.4, 1.45, "cam", (0, 48))
    with pytest.raises(ValueError, match="tool"):
        cast_camera(scene, model, 0.4, 1.45, "nope", (64, 48))
    with pytest.raises(ValueError):
        cast_camera(scene, model, float("nan"), 1.45, "cam", (64, 48))


#: Depth from Embree's single-precision hit distance against the refined one: float's 6e-8
#: relative rounding of origin, direction and distance through the ~20 operations of the
#: traversal's intersection test, on an oblique wall (up to ~10x): 1e-5 of the depth.
DEPTH_SINGLE_REL = 1e-5


def test_depth_image_is_the_depth_of_the_camera_rays(model):
    phi, theta = 0.4, 1.45
    scene, _, _ = oblique_wall(model, phi, theta)
    rays = scene.ray_scene()
    w, h = 37, 23   # partial 4 x 4 packets at the right and bottom
    hits, axial = cast_camera(scene, model, phi, theta, "cam", (w, h), (0.3, -0.2))
    depth, ids = rays.depth_image(model, phi, theta, "cam", w, h, 0.3, -0.2, threads=2, geometry=True)
    np.testing.assert_array_equal(ids, hits.hit)
    expected = np.where(hits.hit >= 0, hits.distance * axial, np.inf)
    np.testing.assert_allclose(depth, expected, rtol=DEPTH_SINGLE_REL)
    # Into the caller's buffers: the same values, the same arrays back.
    out, ids_out = np.full((h, w), -1.0), np.full((h, w), -9, dtype=np.int32)
    got, got_ids = rays.depth_image(model, phi, theta, "cam", w, h, 0.3, -0.2, out=out, geometry_out=ids_out)
    assert got is out and got_ids is ids_out
    np.testing.assert_array_equal(out, depth)
    np.testing.assert_array_equal(ids_out, ids)
    assert rays.depth_image(model, phi, theta, "cam", w, h)[1] is None
    with pytest.raises(ValueError, match="out must be a writeable, C-contiguous array of shape"):
        rays.depth_image(model, phi, theta, "cam", w, h, out=np.zeros((h, w + 1)))
    with pytest.raises(ValueError, match="out must be a numpy array of float64"):
        rays.depth_image(model, phi, theta, "cam", w, h, out=np.zeros((h, w), dtype=np.float32))


def test_every_build_quality_finds_the_same_hits(model):
    phi, theta = 0.4, 1.45
    scene, _, _ = oblique_wall(model, phi, theta)
    meshes = [(s.vertices, s.triangles) for s in scene.surfaces]
    hits = [rtsceres._core.RayScene(meshes, build_quality=q).cast_camera(model, phi, theta, "cam", 32, 24)
            for q in ("low", "medium", "high")]
    for other in hits[:2]:
        np.testing.assert_array_equal(other[1], hits[2][1])
        np.testing.assert_allclose(other[0], hits[2][0], rtol=1e-12)
    with pytest.raises(ValueError, match="build_quality must be 'low', 'medium' or 'high'"):
        rtsceres._core.RayScene(meshes, build_quality="fastest")


@pytest.mark.parametrize("size, offset", [((37, 23), (0.3, -0.2)), ((64, 48), (0.0, 0.0))])
def test_pinhole_depth_image_is_the_ray_plane_closed_form(model, size, offset):
    """A camera without lens distortion (the depth image's pinhole tiles, skewed): every pixel's
    depth against the ray-plane intersection in numpy, from K^-1 [u + du, v + dv, 1]."""
    pinhole = model.copy()
    cam = rtsceres.CameraIntrinsics(fu=820.0, fv=800.0, cu=31.3, cv=22.8, skew=1.5, width=size[0], height=size[1])
    pinhole.cameras = {"cam": cam}
    phi, theta = 0.4, 1.45
    scene, origin, normal = oblique_wall(pinhole, phi, theta)
    w, h = size
    depth, ids = scene.ray_scene().depth_image(pinhole, phi, theta, "cam", w, h, *offset, threads=2, geometry=True)
    pose = pinhole.tool_pose("cam", phi, theta)
    v, u = np.mgrid[0:h, 0:w].astype(float)
    yn = (v + offset[1] - cam.cv) / cam.fv
    xn = (u + offset[0] - cam.cu - cam.skew * yn) / cam.fu
    rays = np.stack([xn, yn, np.ones_like(xn)], axis=-1) @ pose[:3, :3].T   # unit z in the camera frame
    expected = (origin - pose[:3, 3]) @ normal / (rays @ normal)
    np.testing.assert_array_equal(ids, 0)   # the wall fills the image
    np.testing.assert_allclose(depth, expected, rtol=DEPTH_SINGLE_REL)
