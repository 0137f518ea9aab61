"""The packet path of grey images (``RayScene.render_grey``: camera rays traced in 4 x 4 pixel tiles,
only what the shading needs kept of each hit) against the refined path it stands in for
(``render(..., refined=True)``: every sample cast by cast_camera and refined in double precision)
and against an independent numpy ray-quad intersection with the texture's own Python lookup."""

import numpy as np
import pytest

import rtsceres
from conftest import EXACT
from rtsceres.scene.rendering import IMAGE_SAMPLE_RELATIVE_ERROR, sample_offsets
from rtsceres.scene.textures import ImageTexture

CAMERA = rtsceres.CameraIntrinsics(fu=820.0, fv=800.0, cu=157.3, cv=121.8, skew=1.5, width=320, height=240)
#: Texels across the test textures at most (53 x 37 below).
TEXELS = 53
#: A sample's grey level moves by its texture coordinates' error (IMAGE_SAMPLE_RELATIVE_ERROR of the
#: unit texture square) times the texels per unit (TEXELS) times the largest step between two texels
#: (1, random texels), plus the headlight's inverse square of the distance (twice the relative error
#: of the distance, on irradiances below 2): 5.5e-4, a seventh of an 8-bit grey level.
IMAGE_TOLERANCE = IMAGE_SAMPLE_RELATIVE_ERROR * (TEXELS + 2 * 2)


@pytest.fixture(scope="module")
def model():
    m = rtsceres.VirtualRTS.preset("plt300").truth
    m.cameras = {"cam": CAMERA}
    return m


def quads():
    """A textured board in front of a plain wall (random texels: the texture's largest step is ~1)."""
    scene = rtsceres.Scene()
    texels = np.random.default_rng(3).integers(0, 256, (37, TEXELS)).astype(np.uint8)
    board = ((-1.1, 8.0, 0.9), (2.2, 0.0, 0.0), (0.0, 0.3, -1.8))
    scene.add_quad("board", *board, texture=ImageTexture(texels), albedo=0.8)
    scene.add_quad("wall", (-6.0, 12.0, 4.0), (12.0, 0.0, 0.0), (0.0, 0.0, -8.0), albedo=0.6)
    return scene, board


def terrain():
    x, y = np.meshgrid(np.linspace(-20.0, 20.0, 41), np.linspace(2.0, 60.0, 41))
    z = -1.6 + 0.4 * np.sin(0.3 * x) * np.cos(0.2 * y)
    vertices = np.stack([x.ravel(), y.ravel(), z.ravel()], axis=-1)
    cells = (np.arange(40)[:, None] * 41 + np.arange(40)[None, :]).ravel()
    triangles = np.concatenate([np.stack([cells, cells + 1, cells + 42], -1),
                                np.stack([cells, cells + 42, cells + 41], -1)])
    scene = rtsceres.Scene()
    scene.add_mesh("terrain", vertices, triangles, albedo=0.7)
    return scene


LIGHTS = {"unlit": None,
          "sun and headlight": rtsceres.Lighting(ambient=0.05, sun=0.5, sun_direction=(0.3, -0.2, 1.0), headlight=0.6,
                                                 headlight_distance=7.0)}


def interior(hit):
    """Pixels whose 3 x 3 neighbourhood shows one surface (off every silhouette edge)."""
    padded = np.pad(hit, 1, mode="edge")
    same = np.ones(hit.shape, bool)
    for dy in (0, 1, 2):
        for dx in (0, 1, 2):
            same &= padded[dy:dy + hit.shape[0], dx:dx + hit.shape[1]] == hit
    return same


@pytest.mark.parametrize("light", LIGHTS)
@pytest.mark.parametrize("samples", [1, 4, 9])
@pytest.mark.parametrize("name", ["quads", "terrain"])
def test_the_packet_image_is_the_refined_one_within_its_precision(model, name, samples, light):
    scene, target = (quads()[0], (0.0, 8.0, 0.0)) if name == "quads" else (terrain(), (0.0, 30.0, -1.6))
    aim = model.aim(target)
    kwargs = dict(samples=samples, lighting=LIGHTS[light], background=0.3)
    fast = rtsceres.render(model, aim.phi, aim.theta, scene, **kwargs)
    reference = rtsceres.render(model, aim.phi, aim.theta, scene, refined=True, **kwargs)
    assert (reference.hit >= 0).mean() > 0.2   # the surfaces are in view
    # the pixel centres are refined on both paths: the same surfaces, distances and depths
    np.testing.assert_array_equal(fast.hit, reference.hit)
    hit = reference.hit >= 0
    np.testing.assert_allclose(fast.distance[hit], reference.distance[hit], rtol=0, atol=EXACT)
    np.testing.assert_allclose(fast.depth[hit], reference.depth[hit], rtol=0, atol=EXACT)
    assert np.all(np.isinf(fast.distance[~hit])) and np.all(np.isinf(fast.depth[~hit]))
    inside = interior(reference.hit)
    assert inside.mean() > 0.8
    gap = np.abs(fast.image - reference.image)
    assert gap[inside].max() < IMAGE_TOLERANCE
    # on a silhouette edge a sample may see the other side: a share of the pixel at most
    assert gap.max() <= 1.0 and np.mean(gap > IMAGE_TOLERANCE) < 0.05


def test_the_packet_image_is_the_numpy_ray_quad_image(model):
    scene, (origin, u_edge, v_edge) = quads()
    board = scene.surfaces[0]
    origin, u_edge, v_edge = (np.array(x, dtype=float) for x in (origin, u_edge, v_edge))
    aim = model.aim((0.0, 8.0, 0.0))
    samples = 4
    result = rtsceres.render(model, aim.phi, aim.theta, scene, samples=samples, background=0.3)
    # independent: each sample ray from the model's backprojection, solved against the board's
    # plane o + r d = origin + s u_edge + t v_edge by numpy, shaded by the texture's Python lookup
    centre = model.backproject(aim.phi, aim.theta, 0.0, 0.0, 0.0)
    v, u = np.mgrid[0:CAMERA.height, 0:CAMERA.width].astype(float)
    expected = np.zeros(u.shape)
    on_board = np.zeros(u.shape, int)
    near_edge = np.zeros(u.shape, bool)
    wall = 0.6
    for du, dv in sample_offsets(samples):
        d = model.backproject(aim.phi, aim.theta, u + du, v + dv, 1.0) - centre
        a = np.stack([np.broadcast_to(u_edge, d.shape), np.broadcast_to(v_edge, d.shape), -d], axis=-1)
        s, t, r = np.moveaxis(np.linalg.solve(a, np.broadcast_to(centre - origin, d.shape)[..., None])[..., 0], -1, 0)
        inside = (s >= 0) & (s <= 1) & (t >= 0) & (t <= 1) & (r > 0)
        near_edge |= np.minimum(np.minimum(np.abs(s), np.abs(1 - s)), np.minimum(np.abs(t), np.abs(1 - t))) < 1e-3
        value = board.grey_albedo * board.texture.lookup(np.clip(s, 0, 1), np.clip(t, 0, 1))
        expected += np.where(inside, value, wall)   # the wall fills the whole view behind the board
        on_board += inside
    expected /= samples
    whole = ((on_board == 0) | (on_board == samples)) & ~near_edge
    assert (on_board == samples).sum() > 5000 and whole.mean() > 0.95
    np.testing.assert_allclose(result.image[whole], expected[whole], rtol=0, atol=IMAGE_TOLERANCE)
    # coverage: the pixel centres on the board are those numpy finds on it, but for edge pixels
    d = model.backproject(aim.phi, aim.theta, u, v, 1.0) - centre
    a = np.stack([np.broadcast_to(u_edge, d.shape), np.broadcast_to(v_edge, d.shape), -d], axis=-1)
    s, t, _ = np.moveaxis(np.linalg.solve(a, np.broadcast_to(centre - origin, d.shape)[..., None])[..., 0], -1, 0)
    numpy_board = (s >= 0) & (s <= 1) & (t >= 0) & (t <= 1)
    differ = (result.hit == 0) != numpy_board
    assert not np.any(differ & ~near_edge)


def test_render_grey_refuses_bad_input_with_a_clear_message(model):
    scene, _ = quads()
    ray_scene = scene.ray_scene()
    aim = model.aim((0.0, 8.0, 0.0))
    args = (model, aim.phi, aim.theta, "cam", 32, 24)
    with pytest.raises(ValueError, match="surfaces for a scene of 2 meshes"):
        ray_scene.render_grey(*args, np.zeros((1, 2)), [("uniform", 1.0)], 0.0)
    with pytest.raises(ValueError, match=r"offsets must have shape \(S, 2\)"):
        ray_scene.render_grey(*args, np.zeros((3,)), [("uniform", 1.0)] * 2, 0.0)
    with pytest.raises(ValueError, match="sub-pixel offsets must be finite"):
        ray_scene.render_grey(*args, np.array([[np.nan, 0.0]]), [("uniform", 1.0)] * 2, 0.0)
    with pytest.raises(ValueError, match="refined must be True"):
        rtsceres.render(model, aim.phi, aim.theta, scene, size=(32, 24), refined="yes")


def test_a_camera_with_lens_distortion_takes_its_own_rays_on_both_paths(model):
    # the packet path makes a distorted camera's rays by CameraIntrinsics.ray, as cast_camera does
    distorted = model.copy()
    distorted.cameras = {"cam": rtsceres.CameraIntrinsics(fu=820.0, fv=800.0, cu=157.3, cv=121.8, skew=1.5, width=320,
                                                          height=240, distortion=(-0.12, 0.03, 0.001, -0.0005, 0.0))}
    scene, _ = quads()
    aim = distorted.aim((0.0, 8.0, 0.0))
    for samples in (1, 4):
        fast = rtsceres.render(distorted, aim.phi, aim.theta, scene, samples=samples, background=0.3)
        reference = rtsceres.render(distorted, aim.phi, aim.theta, scene, samples=samples, background=0.3,
                                    refined=True)
        np.testing.assert_array_equal(fast.hit, reference.hit)
        np.testing.assert_array_equal(fast.depth, reference.depth)   # the same rays and refinement
        inside = interior(reference.hit)
        assert np.abs(fast.image - reference.image)[inside].max() < IMAGE_TOLERANCE
    # and the distortion is seen: the pinhole camera's image differs
    pinhole = rtsceres.render(model, aim.phi, aim.theta, scene, background=0.3)
    assert np.sum(pinhole.hit != fast.hit) > 100   # the board's edges move (measured: 329 pixels)
