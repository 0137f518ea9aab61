// Depth images: the first hit of every pixel's view ray as depth along the camera's principal
// axis, written straight into caller-owned buffers, with nothing else computed per pixel.
#pragma once

#include <cstdint>

#include "rtsceres/rendering/camera_rays.hpp"
#include "rtsceres/rendering/scene_geometry.hpp"

namespace rtsceres {

/// Where `render_depth` writes, width x height entries each, row-major (caller-owned):
/// - depth: metres along the principal axis to the first surface (distance x axial cosine), +inf
///   for a miss;
/// - geometry (optional): the mesh index of the hit, -1 for a miss.
struct DepthBuffers {
  double* depth;
  std::int32_t* geometry = nullptr;
};

/// The depth of every pixel of a width x height image of `camera`, along the same view rays as
/// cast_pixel_rays (through (column + du, row + dv), lens distortion removed). The rays are traced
/// in tiles of 4 x 4 neighbouring pixels, in packets of the scene's native width (the whole tile
/// with AVX-512, two rows of it with AVX2), two whole tiles of a camera without lens distortion as
/// one stream of 32 rays, which traverse the BVH together, and the depth is
/// Embree's single-precision hit distance (relative error ~1e-6: an image, not a measurement;
/// cast_pixel_rays refines every hit in double precision). `threads` <= 0: one per hardware
/// thread. Throws std::invalid_argument for a bad size or offset, or a pixel where the lens
/// distortion is not one-to-one (the buffers are then partly written).
void render_depth(const SceneGeometry& scene, const CameraView& camera, int width, int height, double du, double dv,
                  const DepthBuffers& out, int threads = 0);

}  // namespace rtsceres
