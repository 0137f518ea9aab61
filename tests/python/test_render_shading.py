"""The C++ shading of grey images (``_core.accumulate_grey``) against the numpy shading it replaces
(`rtsceres.scene.ray_casting.shade` and `Lighting.irradiance`), which stays the reference: the same
renders, one through each path, on a textured quad, a checkerboard, prism discs and a terrain, unlit
and lit, with one and with several rays per pixel."""

import numpy as np
import pytest

import rtsceres
from rtsceres import _core
from rtsceres.scene import rendering
from rtsceres.scene.ray_casting import cast_camera, shade
from rtsceres.scene.textures import ImageTexture, Texture

#: Both paths do the same double-precision operations in the same order; the one that may differ is
#: the sun's n . s (numpy's matmul may sum its three products in another order), a few ulp of a grey
#: level in [0, 1]. 1e-12 is far below the 1/65535 of a 16-bit grey level and above any such
#: round-off (measured: 0 unlit, <= 2.3e-16 lit).
SHADING_TOLERANCE = 1e-12

CAMERA = rtsceres.CameraIntrinsics(fu=820.0, fv=800.0, cu=157.3, cv=121.8, skew=1.5, width=320, height=240)


@pytest.fixture(scope="module")
def model():
    m = rtsceres.VirtualRTS.preset("plt300").truth
    m.cameras = {"cam": CAMERA}
    return m


def textured_quad():
    scene = rtsceres.Scene()
    texels = np.random.default_rng(3).integers(0, 256, (37, 53)).astype(np.uint8)
    scene.add_quad("board", (-1.1, 8.0, 0.9), (2.2, 0.0, 0.0), (0.0, 0.3, -1.8), texture=ImageTexture(texels),
                   albedo=0.8)
    scene.add_quad("wall", (-6.0, 12.0, 4.0), (12.0, 0.0, 0.0), (0.0, 0.0, -8.0), albedo=(0.9, 0.5, 0.2))
    return scene, (0.0, 8.0, 0.0)


def checkerboard():
    scene = rtsceres.Scene()
    scene.add_quad("board", (-1.0, 8.0, 0.8), (2.0, 0.4, 0.0), (0.0, 0.2, -1.6),
                   texture=rtsceres.Checkerboard(9, 7, dark=0.1, light=0.9))
    return scene, (0.0, 8.0, 0.0)


def prisms():
    scene = rtsceres.Scene()
    for k in range(5):
        scene.add_prism(f"P{k}", (-0.2 + 0.1 * k, 6.0, 0.05 * k), diameter=0.062, constant=0.0)
    scene.add_quad("wall", (-3.0, 9.0, 2.0), (6.0, 0.0, 0.0), (0.0, 0.0, -4.0), albedo=0.4)
    return scene, (0.0, 6.0, 0.1)


def terrain():
    x, y = np.meshgrid(np.linspace(-20.0, 20.0, 41), np.linspace(2.0, 60.0, 41))
    z = -1.6 + 0.4 * np.sin(0.3 * x) * np.cos(0.2 * y)
    vertices = np.stack([x.ravel(), y.ravel(), z.ravel()], axis=-1)
    i = np.arange(40)[:, None] * 41 + np.arange(40)[None, :]
    cells = i.ravel()
    triangles = np.concatenate([np.stack([cells, cells + 1, cells + 42], -1), np.stack([cells, cells + 42, cells + 41], -1)])
    scene = rtsceres.Scene()
    scene.add_mesh("terrain", vertices, triangles, albedo=0.7)
    return scene, (0.0, 30.0, -1.6)


SCENES = {"textured quad": textured_quad, "checkerboard": checkerboard, "prisms": prisms, "terrain": terrain}
LIGHTS = {"unlit": None,
          "sun": rtsceres.Lighting.from_sun(0.7, 0.5, sun=0.7, ambient=0.1),
          "sun and headlight": rtsceres.Lighting(ambient=0.05, sun=0.5, sun_direction=(0.3, -0.2, 1.0), headlight=0.6,
                                                 headlight_distance=7.0)}


def render_both(model, scene, target, monkeypatch, **kwargs):
    """The C++ and the numpy shading of the same refined casts. Both use ``refined=True``: the grey
    images of the default packet path keep single-precision hits off the pixel centres, which the
    numpy shading never sees (test_render_packets checks that path against this one)."""
    aim = model.aim(target)
    assert rendering._grey_table(scene.surfaces) is not None   # the C++ path is the one taken
    fast = rtsceres.render(model, aim.phi, aim.theta, scene, refined=True, **kwargs)
    with monkeypatch.context() as patch:
        patch.setattr(rendering, "_grey_table", lambda surfaces: None)
        reference = rtsceres.render(model, aim.phi, aim.theta, scene, **kwargs)
    return fast, reference


@pytest.mark.parametrize("light", LIGHTS)
@pytest.mark.parametrize("name", SCENES)
def test_the_cpp_shading_gives_the_numpy_image(model, monkeypatch, name, light):
    scene, target = SCENES[name]()
    fast, reference = render_both(model, scene, target, monkeypatch, lighting=LIGHTS[light], background=0.3)
    assert fast.image.dtype == reference.image.dtype and fast.image.shape == reference.image.shape
    assert (reference.hit >= 0).mean() > 0.05   # the scene is in view
    np.testing.assert_allclose(fast.image, reference.image, rtol=0.0, atol=SHADING_TOLERANCE)
    assert np.array_equal(fast.to_uint(8), reference.to_uint(8))
    assert np.array_equal(fast.hit, reference.hit) and np.array_equal(fast.depth, reference.depth)


@pytest.mark.parametrize("name", ["textured quad", "checkerboard"])
def test_the_cpp_shading_sums_every_sample_like_numpy(model, monkeypatch, name):
    scene, target = SCENES[name]()
    fast, reference = render_both(model, scene, target, monkeypatch, samples=5, exposure=1.3,
                                  lighting=LIGHTS["sun and headlight"])
    np.testing.assert_allclose(fast.image, reference.image, rtol=0.0, atol=SHADING_TOLERANCE)


def test_accumulate_grey_adds_the_numpy_shading_into_the_callers_image(model):
    scene, target = textured_quad()
    aim = model.aim(target)
    hits, _ = cast_camera(scene, model, aim.phi, aim.theta, "cam", (CAMERA.width, CAMERA.height), normals=True)
    light = LIGHTS["sun and headlight"]
    out = np.full(hits.hit.shape, 0.25)
    _core.accumulate_grey(out, hits.hit, hits.texture, hits.normal, hits.cosine, hits.distance,
                          rendering._grey_table(scene.surfaces), 0.3, rendering._lighting_terms(light))
    expected = 0.25 + shade(scene, hits, 0.3) * light.irradiance(hits.hit, hits.normal, hits.cosine, hits.distance)
    np.testing.assert_allclose(out, expected, rtol=0.0, atol=SHADING_TOLERANCE)


def test_a_texture_given_transposed_is_shaded_like_numpy(model, monkeypatch):
    scene = rtsceres.Scene()
    texels = np.random.default_rng(5).random((41, 29))
    scene.add_quad("board", (-1.1, 8.0, 0.9), (2.2, 0.0, 0.0), (0.0, 0.0, -1.8), texture=ImageTexture(texels.T))
    assert not scene.surfaces[0].texture.image.flags.c_contiguous   # the case: strides the C++ cannot read
    fast, reference = render_both(model, scene, (0.0, 8.0, 0.0), monkeypatch)
    np.testing.assert_allclose(fast.image, reference.image, rtol=0.0, atol=SHADING_TOLERANCE)


class Stripes(Texture):
    """A texture only Python shades: the render falls back to numpy for it."""

    def lookup(self, s, t):
        return np.where(np.asarray(s) < 0.5, 0.2, 0.8)


def test_other_textures_and_colour_are_shaded_in_numpy(model):
    scene = rtsceres.Scene()
    scene.add_quad("board", (-1.1, 8.0, 0.9), (2.2, 0.0, 0.0), (0.0, 0.0, -1.8), texture=Stripes())
    assert rendering._grey_table(scene.surfaces) is None
    aim = model.aim((0.0, 8.0, 0.0))
    image = rtsceres.render(model, aim.phi, aim.theta, scene).image
    assert set(np.unique(image)) == {0.0, 0.2, 0.8}


def test_accumulate_grey_refuses_what_it_cannot_shade():
    hit = np.zeros((2, 3), dtype=np.int32)
    out = np.zeros((2, 3))
    with pytest.raises(ValueError, match="hit index 1"):
        _core.accumulate_grey(out, hit + 1, None, None, None, None, [("uniform", 1.0)], 0.0)
    with pytest.raises(ValueError, match="texture coordinates"):
        _core.accumulate_grey(out, hit, None, None, None, None, [("checker", 1.0, 2, 2, 0.0, 1.0)], 0.0)
    with pytest.raises(ValueError, match="shape"):
        _core.accumulate_grey(out, np.zeros((3, 2), dtype=np.int32), None, None, None, None, [("uniform", 1.0)], 0.0)
    with pytest.raises(TypeError, match="C-ordered"):
        _core.accumulate_grey(out, hit.astype(np.int64), None, None, None, None, [("uniform", 1.0)], 0.0)
    with pytest.raises(ValueError, match="normals"):
        _core.accumulate_grey(out, hit, None, None, None, None, [("uniform", 1.0)], 0.0, (0.2, 0.8, (0, 0, 1), 0, None))
