"""Camera images of the surfaces of a `Scene`, rendered through the model's own camera.

``render(model, phi, theta, scene, tool="cam", samples=4)`` casts, for every pixel, `samples`
view rays of the model's own camera: from the camera centre along the ray of
``model.backproject(phi, theta, u, v, d)`` (eq. 12, 96: exactly the calibrated camera, lens
distortion included, whatever the model holds). The C++ core makes these rays from the model and
casts them on every core; each pixel then averages what its rays see: its reflectance (albedo x
texture, bilinear for image textures; `background` where nothing is hit), times the irradiance of
the `lighting` if one is given.

- Two paths, one image (to the precision below): a grey image of the built-in textures (image textures,
  checkerboards, plain albedos) is traced and shaded in C++ in one pass
  (``RayScene.render_grey``: 4 x 4 pixel tiles in ray packets, only what the shading needs kept of
  each hit, shaded by the C++ grey shading band by band). Its pixel centres (distance, depth,
  hit, and the shading of a sample at the centre) are refined in double precision like every cast;
  its other samples keep Embree's single-precision hits, whose texture coordinates and distances
  are good to `IMAGE_SAMPLE_RELATIVE_ERROR` (an image needs no 1e-9 m). ``refined=True``, colour
  images and user `Texture` subclasses cast every sample with
  `rtsceres.scene.ray_casting.cast_camera` (each hit refined) and shade its buffers (in C++ for a
  grey image of the built-in textures, else in numpy).
- Pixels: centres at integers (u right, v down), the convention of ``model.project``; the image
  is (height, width) from the camera's intrinsics (or `size`).
- Supersampling: `samples` = n^2 rays per pixel sit on a regular n x n grid over the pixel; any
  other count on the low-discrepancy R2 sequence frac(0.5 + k (1/g, 1/g^2)) - 0.5 (g = 1.3247...,
  the plastic number), shifted so that its mean is the pixel centre. Averaging them is a box
  filter over the pixel: edges are anti-aliased, and since the samples' centroid is the pixel
  centre their position is unbiased (an off-centre pattern would shift every edge by its mean).
- Lighting (`rtsceres.scene.lighting.Lighting`): None (the default) is the unlit image, reflectance
  only, as if every surface were lit to make white grey level 1. A `Lighting` multiplies the
  reflectance of each hit by the Lambertian irradiance E = ambient + sun max(0, n . s) + headlight
  |n . r| (optionally with inverse-square falloff), n the normal facing the camera, s the
  direction towards the sun, r the view ray; no cast shadows. The background is not lit.
- Colour: grey by default, an image (H, W). With ``color=True`` the image is linear RGB (H, W, 3):
  RGB albedos and colour image textures in colour, grey ones in every channel, `background` a
  grey level or an RGB triple; the lighting is white (the same E in every channel). A grey
  render shows colour surfaces in their Rec. 601 grey (0.299 R + 0.587 G + 0.114 B of the
  albedo, and of the texture), as before colour existed.
- Exposure: the values are multiplied by `exposure` and clipped to [0, 1].
- Sensor noise (`SensorNoise`, seeded): shot noise (Poisson in electrons, `full_well` electrons at
  level 1) and Gaussian read noise (electrons), then clipping; independent per channel.
- Depth: ``distance`` is the ray length from the camera centre to the surface at the pixel centre
  (what ``backproject`` takes), ``depth`` its component along the principal axis (``project``'s
  depth); both inf where nothing was hit, ``hit`` -1 there.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Optional, Tuple

import numpy as np

from rtsceres import _core
from rtsceres.common.limits import INT_MAX, check_output_bytes, integer_in
from rtsceres.scene.lighting import Lighting
from rtsceres.scene.png import write_png
from rtsceres.scene.ray_casting import cast_camera, shade
from rtsceres.scene.textures import Checkerboard, ImageTexture

__all__ = ["RenderResult", "SensorNoise", "render", "sample_offsets"]

_PLASTIC = 1.32471795724474602596   # the real root of x^3 = x + 1

#: Rays per pixel at most: a 64 x 64 grid, finer than any anti-aliasing needs (the command line
#: offers 1024); the time of a render grows with it.
MAX_SAMPLES = 64 * 64
#: Relative error of the shading inputs (texture coordinates, distances) of the samples of the
#: packet path, off the pixel centres: Embree's single-precision hits, a few float round-offs
#: (2^-24 each) of the triangle and the distance; 1e-5 bounds them with margin, where a texel of
#: a 4096-texel texture is 2.4e-4 and an 8-bit grey level 3.9e-3 (the C++ kImageSampleRelativeError).
IMAGE_SAMPLE_RELATIVE_ERROR = 1e-5
#: Threads of the ray caster at most (0: all cores).
MAX_THREADS = 1024
#: Memory per pixel of a render, bytes: one pass of the caster's per-pixel arrays (distance,
#: hit, triangle, barycentric, cosine, texture, normal, axial: 88), the shaded and accumulated
#: values (16), the result's image, distance, depth and hit (28), and the shading's masks and
#: lookups; rounded up. A colour render holds three channels where a grey one holds one.
RENDER_BYTES_PER_PIXEL = 192
RENDER_BYTES_PER_PIXEL_COLOR = 288


def sample_offsets(samples: int) -> np.ndarray:
    """(samples, 2) sub-pixel offsets (du, dv): a regular n x n grid for samples = n^2, otherwise
    the R2 sequence shifted so that its mean is (0, 0) (module docstring)."""
    n = math.isqrt(samples)
    if n * n == samples:
        g = (np.arange(n) + 0.5) / n - 0.5
        du, dv = np.meshgrid(g, g)
        return np.stack([du.ravel(), dv.ravel()], axis=-1)
    k = np.arange(samples)[:, None]
    a = np.array([1.0 / _PLASTIC, 1.0 / _PLASTIC ** 2])
    offsets = (0.5 + k * a) % 1.0 - 0.5
    return offsets - offsets.mean(axis=0)


@dataclasses.dataclass(frozen=True)
class SensorNoise:
    """Shot and read noise of an image sensor: `full_well` electrons at grey level 1 (Poisson
    shot noise), `read_noise` electrons rms (Gaussian), from a generator seeded with `seed`."""

    full_well: float = 10000.0
    read_noise: float = 5.0
    seed: int = 0

    def __post_init__(self):
        if not (isinstance(self.full_well, (int, float)) and math.isfinite(self.full_well) and self.full_well > 0):
            raise ValueError(f"SensorNoise full_well must be a positive number of electrons, got {self.full_well!r}")
        if not (isinstance(self.read_noise, (int, float)) and math.isfinite(self.read_noise) and self.read_noise >= 0):
            raise ValueError(f"SensorNoise read_noise must be a non-negative number of electrons, got {self.read_noise!r}")

    def apply(self, image: np.ndarray) -> np.ndarray:
        rng = np.random.default_rng(self.seed)
        electrons = rng.poisson(image * self.full_well).astype(float)
        electrons += rng.normal(0.0, self.read_noise, image.shape)
        return np.clip(electrons / self.full_well, 0.0, 1.0)


@dataclasses.dataclass(frozen=True)
class RenderResult:
    """A rendered image (module docstring): ``image`` (H, W) grey levels in [0, 1] (or (H, W, 3)
    RGB for ``color=True``); ``distance``, ``depth`` (H, W) m; ``hit`` (H, W) int32 index into
    ``names`` (the scene's surfaces), -1 for background."""

    image: np.ndarray
    distance: np.ndarray
    depth: np.ndarray
    hit: np.ndarray
    names: tuple

    def to_uint(self, bits: int = 8) -> np.ndarray:
        """The image quantised to 8 or 16 bits (round to nearest of 2^bits - 1 levels)."""
        if bits not in (8, 16):
            raise ValueError(f"bits must be 8 or 16, got {bits!r}")
        scale = (1 << bits) - 1
        return np.rint(self.image * scale).astype(np.uint8 if bits == 8 else np.uint16)

    def save_png(self, path, *, bits: int = 8, overwrite: bool = False) -> None:
        """The image as an 8- or 16-bit grayscale (or RGB) PNG (atomic; no file replaced unless
        `overwrite`)."""
        write_png(path, self.to_uint(bits), overwrite=overwrite)


def _camera_size(model, tool: str, size) -> Tuple[int, int]:
    if size is not None:
        try:
            w, h = size
            w, h = (integer_in(x, f"size[{k}]", 1, INT_MAX, "of pixels") for k, x in enumerate((w, h)))
        except TypeError:
            raise ValueError(f"size must be (width, height) in pixels, got {size!r}") from None
        except ValueError as exc:
            if "size[" in str(exc):
                raise
            raise ValueError(f"size must be (width, height) in pixels, got {size!r}") from None
    else:
        cameras = model.cameras
        if tool not in cameras:
            known = ", ".join(map(repr, cameras)) or "(none)"
            raise ValueError(f"the model has no camera {tool!r}; its cameras are: {known}")
        w, h = cameras[tool].width, cameras[tool].height
        if w <= 0 or h <= 0:
            raise ValueError(f"camera {tool!r} has no image size; pass size=(width, height)")
    if w <= 0 or h <= 0:
        raise ValueError(f"size must be positive pixels, got {(w, h)!r}")
    return w, h


def _background(background, color: bool):
    """The background as a grey level, or for `color` an RGB (3,) array, checked to lie in [0, 1]."""
    if color and isinstance(background, (tuple, list, np.ndarray)):
        try:
            rgb = np.array(background, dtype=float)
        except (TypeError, ValueError):
            rgb = np.zeros(0)
        if rgb.shape != (3,) or not np.all(np.isfinite(rgb)) or rgb.min() < 0.0 or rgb.max() > 1.0:
            raise ValueError(f"background must be a grey level or an RGB triple in [0, 1], got {background!r}")
        return rgb
    if isinstance(background, (tuple, list, np.ndarray)):
        raise ValueError(f"background must be a grey level in [0, 1] for a grey render (an RGB triple needs "
                         f"color=True), got {background!r}")
    if not isinstance(background, (int, float, np.floating, np.integer)) or not math.isfinite(background):
        raise ValueError(f"background must be a finite number, got {background!r}")
    if not 0.0 <= background <= 1.0:
        raise ValueError(f"background must be a grey level in [0, 1], got {background!r}")
    return float(background)


def _grey_table(surfaces):
    """Each surface as the C++ grey shading (``_core.accumulate_grey``) takes it, or None if a
    surface's texture is of a kind only its own Python ``lookup`` shades (a user's Texture subclass);
    the render then shades in numpy (`shade`, the reference the C++ shading repeats)."""
    table = []
    for surface in surfaces:
        texture = surface.texture
        if texture is None:
            table.append(("uniform", surface.grey_albedo))
        elif type(texture) is ImageTexture:
            # C order, as the C++ lookup reads it (an image given transposed keeps its strides)
            table.append(("image", surface.grey_albedo, np.ascontiguousarray(texture.image)))
        elif type(texture) is Checkerboard:
            table.append(("checker", surface.grey_albedo, int(texture.columns), int(texture.rows),
                          float(texture.dark), float(texture.light)))
        else:
            return None
    return table


def _lighting_terms(lighting: Optional[Lighting]):
    """`lighting` as the C++ shading takes it (None: unlit)."""
    if lighting is None:
        return None
    return (lighting.ambient, lighting.sun, tuple(lighting.sun_direction), lighting.headlight,
            lighting.headlight_distance)


def render(model, phi: float, theta: float, scene, *, tool: str = "cam", samples: int = 1,
           size: Optional[Tuple[int, int]] = None, exposure: float = 1.0, background=0.0,
           noise: Optional[SensorNoise] = None, threads: int = 0, lighting: Optional[Lighting] = None,
           color: bool = False, refined: bool = False) -> RenderResult:
    """The image camera `tool` of `model` takes at pointing (phi, theta) (rad) of `scene`'s
    surfaces, with `samples` rays per pixel, unlit or under `lighting`, grey or (`color`) RGB
    (module docstring). `refined`: every sample ray cast and refined in double precision
    (`cast_camera`) rather than traced in packets: slower, and the image is then the numpy
    shading's to round-off (the reference the packet path is tested against)."""
    if isinstance(samples, bool) or not isinstance(samples, (int, np.integer)) or not 1 <= samples <= MAX_SAMPLES:
        raise ValueError(f"samples must be an integer in 1..{MAX_SAMPLES} (rays per pixel, MAX_SAMPLES), got "
                         f"{samples!r}")
    try:
        threads = integer_in(threads, "threads", 0, MAX_THREADS, "(0: all cores)")
    except TypeError as exc:
        raise ValueError(str(exc)) from None
    for name, value in (("phi", phi), ("theta", theta), ("exposure", exposure)):
        if not isinstance(value, (int, float, np.floating, np.integer)) or not math.isfinite(value):
            raise ValueError(f"{name} must be a finite number, got {value!r}")
    if exposure < 0:
        raise ValueError(f"exposure must be >= 0, got {exposure!r}")
    if not isinstance(color, (bool, np.bool_)):
        raise ValueError(f"color must be True (RGB) or False (grey), got {color!r}")
    if not isinstance(refined, (bool, np.bool_)):
        raise ValueError(f"refined must be True (every sample cast and refined) or False, got {refined!r}")
    background = _background(background, bool(color))
    if noise is not None and not isinstance(noise, SensorNoise):
        raise TypeError(f"noise must be a rtsceres.SensorNoise or None, got {type(noise).__name__}")
    if lighting is not None and not isinstance(lighting, Lighting):
        raise TypeError(f"lighting must be a rtsceres.Lighting or None, got {type(lighting).__name__}")
    # one snapshot of the model: another thread may reassign its cameras or tools meanwhile, and
    # every pass below must see the same model (docs/reliability.md, "Thread safety")
    model = model.copy()
    w, h = _camera_size(model, tool, size)
    check_output_bytes(w * h, RENDER_BYTES_PER_PIXEL_COLOR if color else RENDER_BYTES_PER_PIXEL,
                       f"a {w} x {h} render", "render fewer pixels (size=(width, height), or a camera of a "
                       "smaller width and height)")
    normals = lighting is not None and lighting.needs_normals
    accumulated = np.zeros((h, w, 3) if color else (h, w))
    offsets = sample_offsets(int(samples))
    # grey images of the built-in textures are shaded in C++, one pass over the hit buffers into
    # `accumulated`; colour images and other textures in numpy
    table = None if color else _grey_table(scene.surfaces)
    terms = _lighting_terms(lighting)
    names = tuple(s.name for s in scene.surfaces)
    if table is not None and not refined:
        image, distance, depth, hit = scene.ray_scene().render_grey(
            model, float(phi), float(theta), tool, w, h, offsets, table, background, terms, exposure / samples,
            threads)
        if noise is not None:
            image = noise.apply(image)
        return RenderResult(image, distance, depth, hit, names)
    for du, dv in offsets:
        hits, axial = cast_camera(scene, model, phi, theta, tool, (w, h), (du, dv), normals=normals,
                                  threads=threads)
        if table is not None:
            _core.accumulate_grey(accumulated, hits.hit, hits.texture, hits.normal, hits.cosine, hits.distance,
                                  table, background, terms)
            continue
        seen = shade(scene, hits, background, color=bool(color))
        if lighting is not None:
            e = lighting.irradiance(hits.hit, hits.normal, hits.cosine, hits.distance)
            seen *= e[..., None] if color else e
        accumulated += seen
    if samples > 1 or offsets[0].any():   # depth and ids at the pixel centres
        hits, axial = cast_camera(scene, model, phi, theta, tool, (w, h), threads=threads)
    depth = np.multiply(hits.distance, axial, out=axial)   # in place: axial is this render's own array
    depth[hits.hit < 0] = np.inf
    accumulated *= exposure / samples
    image = np.clip(accumulated, 0.0, 1.0, out=accumulated)
    if noise is not None:
        image = noise.apply(image)
    return RenderResult(image, hits.distance, depth, hits.hit, hits.names)
