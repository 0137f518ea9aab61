"""Colour renders: RGB albedos and colour image textures give (H, W, 3) images whose channels are
checked against the grey pipeline, scipy's interpolation and the Rec. 601 weights; RGB PNGs read
back in OpenCV."""

import json

import numpy as np
import pytest

import rtsceres

cv2 = pytest.importorskip("cv2")

#: Sums of a few products of numbers in [0, 1] computed in a different order: a few ulps of 1.
CHANNEL_TOL = 1e-12
REC601 = np.array([0.299, 0.587, 0.114])   # ITU-R BT.601 luma weights


@pytest.fixture(scope="module")
def model():
    return rtsceres.VirtualRTS.preset("plt300").truth


def board(texture=None, albedo=1.0):
    scene = rtsceres.Scene()
    # 0.3 x 0.22 m at 6 m: ~130 x 95 px of the 2600 px focal length, inside the 200 x 150 image
    scene.add_quad("board", (-0.15, 6.0, 1.66), (0.3, 0.02, 0.0), (0.0, 0.05, -0.22), texture=texture, albedo=albedo)
    return scene


def shot(model, scene, **kw):
    aim = model.aim_pixel((0.0, 6.035, 1.55), u=100.0, v=75.0)
    return rtsceres.render(model, aim.phi, aim.theta, scene, size=(200, 150), **kw)


def test_an_rgb_albedo_renders_its_colour_and_its_rec601_grey(model):
    albedo = (0.9, 0.4, 0.1)
    colour = shot(model, board(albedo=albedo), color=True, background=(0.0, 0.2, 1.0))
    assert colour.image.shape == (150, 200, 3)
    hit = colour.hit == 0
    assert hit.any() and (~hit).any()
    np.testing.assert_array_equal(colour.image[hit], np.broadcast_to(albedo, (hit.sum(), 3)))
    np.testing.assert_array_equal(colour.image[~hit], np.broadcast_to((0.0, 0.2, 1.0), ((~hit).sum(), 3)))
    grey = shot(model, board(albedo=albedo))
    assert grey.image.shape == (150, 200)
    np.testing.assert_allclose(grey.image[hit], REC601 @ albedo, rtol=0, atol=CHANNEL_TOL)


def test_a_colour_texture_renders_each_channel_as_a_grey_texture_would(model):
    """The grey renders here take the refined path (``refined=True``), as the colour pipeline always
    does: the grey default traces samples off the pixel centre in single precision, which would
    move them by more than CHANNEL_TOL (test_render_packets bounds that path's error)."""
    rng = np.random.default_rng(7)
    rgb = rng.uniform(0.0, 1.0, (12, 16, 3))
    colour = shot(model, board(rgb, albedo=0.8), color=True, samples=4)
    hit = colour.hit == 0
    assert hit.sum() > 5000 and (~hit).any()
    for c in range(3):   # the grey pipeline on one channel is the colour pipeline's channel c
        channel = shot(model, board(rgb[..., c], albedo=0.8), samples=4, refined=True)
        np.testing.assert_allclose(colour.image[..., c], channel.image, rtol=0, atol=CHANNEL_TOL)
    grey = shot(model, board(rgb, albedo=0.8), samples=4, refined=True)   # grey: Rec. 601 of the colours
    np.testing.assert_allclose(grey.image, colour.image @ REC601, rtol=0, atol=CHANNEL_TOL)


def test_a_grey_scene_in_colour_is_grey_in_every_channel(model):
    scene = board(rtsceres.Checkerboard(6, 5), albedo=0.6)
    colour = shot(model, scene, color=True, lighting=rtsceres.Lighting.from_sun(2.0, 0.5), background=0.3)
    grey = shot(model, scene, lighting=rtsceres.Lighting.from_sun(2.0, 0.5), background=0.3)
    for c in range(3):
        np.testing.assert_array_equal(colour.image[..., c], grey.image)


def test_colour_lookup_is_bilinear_like_scipy():
    ndimage = pytest.importorskip("scipy.ndimage")
    rng = np.random.default_rng(3)
    rgb = rng.uniform(0.0, 1.0, (9, 11, 3))
    texture = rtsceres.ImageTexture((rgb * 65535).round().astype(np.uint16))
    assert texture.channels == 3
    s, t = rng.uniform(0.06, 0.94, 300), rng.uniform(0.06, 0.94, 300)   # inside the texel centres
    ref = texture.rgb
    for c in range(3):
        expected = ndimage.map_coordinates(ref[..., c], [t * 9 - 0.5, s * 11 - 0.5], order=1)
        np.testing.assert_allclose(texture.lookup_rgb(s, t)[:, c], expected, atol=CHANNEL_TOL)
    np.testing.assert_allclose(texture.lookup(s, t), texture.lookup_rgb(s, t) @ REC601, atol=CHANNEL_TOL)


def test_rgb_png_reads_back_in_opencv_at_8_and_16_bits(model, tmp_path):
    rng = np.random.default_rng(5)
    result = shot(model, board(rng.uniform(0, 1, (5, 7, 3))), color=True, background=(0.1, 0.5, 0.9))
    for bits in (8, 16):
        path = tmp_path / f"rgb{bits}.png"
        result.save_png(path, bits=bits)
        back = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
        assert back.dtype == (np.uint8 if bits == 8 else np.uint16)
        np.testing.assert_array_equal(back[..., ::-1], result.to_uint(bits))   # OpenCV reads BGR


def test_bad_colour_input_says_what_is_wrong(model):
    with pytest.raises(ValueError, match="RGB triple"):
        board(albedo=(0.5, 0.5))
    with pytest.raises(ValueError, match=r"\[0, 1\]"):
        board(albedo=(0.5, 1.5, 0.2))
    with pytest.raises(ValueError, match="background"):
        shot(model, board(), color=True, background=(0.1, 0.2))
    with pytest.raises(ValueError, match="grey level"):
        shot(model, board(), background=(0.1, 0.2, 0.3))      # a grey render takes a grey background
    with pytest.raises(ValueError, match="color"):
        shot(model, board(), color="yes")
    with pytest.raises(ValueError, match="RGB image"):
        rtsceres.scene.png.write_png("unused.png", np.zeros((2, 2, 4), dtype=np.uint8))


def test_an_rgb_albedo_survives_a_scene_file(tmp_path):
    from rtsceres.scene.scene_file import load_scene, save_scene

    scene = board(albedo=(0.9, 0.4, 0.1))
    save_scene(scene, tmp_path / "s.json")
    back = load_scene(tmp_path / "s.json")
    assert back.surface("board").albedo == (0.9, 0.4, 0.1)
    spec = json.loads((tmp_path / "s.json").read_text())
    spec["surfaces"][0]["albedo"] = [0.9, 0.4, 1.1]
    (tmp_path / "bad.json").write_text(json.dumps(spec))
    with pytest.raises(ValueError, match="RGB triple"):
        load_scene(tmp_path / "bad.json")
