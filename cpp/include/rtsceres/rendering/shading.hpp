// Shading of camera images: what each pixel's hit shows (the albedo of its surface times its
// texture, bilinear for image textures, exact for checkerboards), lit by an ambient term, a sun and
// a headlight, added into a caller-owned image in one pass over the caster's hit buffers.
#pragma once

#include <cstddef>
#include <cstdint>
#include <vector>

namespace rtsceres {

/// What one surface shows, grey: its albedo times a texture (none, an image, a checkerboard).
struct SurfaceShading {
  enum class Kind { uniform, image, checker };
  Kind kind = Kind::uniform;
  double albedo = 1.0;
  /// image: texels, row-major height x width grey levels in [0, 1] (not owned).
  const double* texels = nullptr;
  std::int64_t texture_width = 0;
  std::int64_t texture_height = 0;
  /// checker: columns x rows squares, `dark` where row + column is even.
  std::int64_t columns = 1;
  std::int64_t rows = 1;
  double dark = 0.0;
  double light = 1.0;
};

/// Lambertian irradiance E = ambient + sun max(0, n . s) + headlight |n . r| f(d), f(d) = 1 or
/// (headlight_distance / d)^2 when headlight_distance > 0; E = 1 where nothing was hit.
struct LightingTerms {
  double ambient = 0.0;
  double sun = 0.0;
  double sun_direction[3] = {0.0, 0.0, 1.0};
  double headlight = 0.0;
  double headlight_distance = 0.0;
};

/// The caster's per-pixel outputs, n entries each (row-major, not owned): the surface index (-1 for
/// a miss), the texture coordinates (2 per pixel; may be null if no surface is textured), the unit
/// normal facing the camera (3 per pixel; needed if the sun shines), |cos| of incidence and the
/// distance (needed for a headlight).
struct HitBuffers {
  const std::int32_t* hit = nullptr;
  const double* texture = nullptr;
  const double* normal = nullptr;
  const double* cosine = nullptr;
  const double* distance = nullptr;
};

/// accumulated[p] += (what pixel p shows) x E(p) for p < n: `background` where nothing was hit,
/// surfaces[hit[p]] otherwise; unlit (E = 1) when `lighting` is null. The same operations in the
/// same order as the numpy shading (rtsceres.scene.ray_casting.shade and Lighting.irradiance), so
/// the sums agree with it to round-off. Throws std::invalid_argument for a hit index outside the
/// surfaces (the image is then partly written) or a missing buffer that a surface or the lighting
/// needs (checked before anything is written).
void accumulate_grey(const std::vector<SurfaceShading>& surfaces, double background, const LightingTerms* lighting,
                     const HitBuffers& hits, std::size_t n, double* accumulated);

/// accumulate_grey for render_grey's samples: with `first` the sum starts from zero, whatever
/// `accumulated` held (0 + (what pixel p shows) x E(p)); with `last` the sum is then finished,
/// min(max(sum x scale, 0), 1), as the numpy render clips the sum times exposure / samples.
void shade_grey(const std::vector<SurfaceShading>& surfaces, double background, const LightingTerms* lighting,
                const HitBuffers& hits, std::size_t n, double* accumulated, bool first, bool last, double scale);

}  // namespace rtsceres
