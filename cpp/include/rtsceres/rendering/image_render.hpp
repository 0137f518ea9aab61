// Grey camera images traced and shaded in one pass: the view rays of bands of pixels go to Embree in
// packets, what the shading needs of each hit is written into the band's own small buffers, and
// accumulate_grey shades the band from them into the caller's image.
#pragma once

#include <cstddef>
#include <cstdint>
#include <vector>

#include "rtsceres/rendering/camera_rays.hpp"
#include "rtsceres/rendering/scene_geometry.hpp"
#include "rtsceres/rendering/shading.hpp"

namespace rtsceres {

/// Relative error of the shading inputs of an image's sample rays (texture coordinates, barycentric
/// coordinates, hit distances): they are Embree's single-precision hits, not refined, so they carry
/// a few float round-offs of the triangle's size and of the distance (2^-24 = 6e-8 each; measured
/// ~1e-7 on the textured quads of the tests). 1e-5 bounds them with margin: a texel of a 4096-texel
/// texture is 2.4e-4 of it, and an 8-bit grey level 3.9e-3. The pixel centres are refined (below).
constexpr double kImageSampleRelativeError = 1e-5;

/// Where render_grey writes, width x height entries each, row-major (caller-owned):
/// - image: scale x (sum over the samples of what each pixel's sample ray shows, accumulate_grey),
///   clipped to [0, 1] (overwritten);
/// - distance, depth, hit (each optional): at the pixel centres (offset (0, 0)), the distance along
///   the unit view ray refined in double precision as cast_pixel_rays does (its ray to double
///   round-off, the same refinement: the same distance to ~1e-15 relative), depth = distance x the
///   ray's cosine to the principal axis, and the surface index; +inf, +inf, -1 where nothing is hit.
struct GreyImageBuffers {
  double* image;
  double* distance = nullptr;
  double* depth = nullptr;
  std::int32_t* hit = nullptr;
};

/// The grey image of `camera` (mesh i of `scene` shown as surfaces[i]) with `samples` rays per pixel
/// through (column + du_k, row + dv_k), offsets = [du_0, dv_0, du_1, dv_1, ...], lens distortion
/// removed (the rays of cast_pixel_rays). Each band of 4 rows is traced in 4 x 4 pixel tiles, in
/// packets of the scene's native width (two whole tiles one stream of 32 rays, which traverse the
/// BVH together), and shaded by accumulate_grey from per-band buffers holding
/// only what the surfaces and the lighting need. A sample at offset (0, 0) is the pixel-centre cast
/// (refined, like cast_pixel_rays); the other samples keep Embree's single-precision hits
/// (kImageSampleRelativeError). `threads` <= 0: one per hardware thread. Throws
/// std::invalid_argument for a bad size, a non-finite offset, fewer surfaces than meshes, or a
/// pixel where the lens distortion is not one-to-one (the buffers are then partly written).
void render_grey(const SceneGeometry& scene, const CameraView& camera, int width, int height, const double* offsets,
                 std::size_t samples, const std::vector<SurfaceShading>& surfaces, double background,
                 const LightingTerms* lighting, double scale, const GreyImageBuffers& out, int threads = 0);

}  // namespace rtsceres
