// Ray casting against a SceneGeometry: Embree finds the first triangle along each ray in single
// precision, then the hit is recomputed in double precision on that triangle (Moller-Trumbore),
// so hit points lie on the surface to round-off.
#pragma once

#include <cstddef>
#include <cstdint>
#include <functional>

#include "rtsceres/rendering/scene_geometry.hpp"

namespace rtsceres {

/// Where `cast_rays` writes its results, one entry per ray (caller-owned, `count` long):
/// - distance: metres along the unit ray direction to the first surface, +inf for a miss;
/// - geometry, primitive: mesh index and triangle index within it, -1 for a miss;
/// - barycentric (count x 2, row-major): (b1, b2) of the hit, x = (1 - b1 - b2) v0 + b1 v1 + b2 v2,
///   0 for a miss;
/// - cosine: |cos| of the angle between the ray and the triangle's normal, 0 for a miss;
/// - texture (optional, count x 2): the mesh's texture coordinates (s, t) interpolated at the hit
///   with the barycentric coordinates, NaN for a miss or a mesh without them;
/// - normal (optional, count x 3): the unit normal of the hit triangle on the side the ray came
///   from (normal . direction <= 0), 0 for a miss.
struct RayHitBuffers {
  double* distance;
  std::int32_t* geometry;
  std::int32_t* primitive;
  double* barycentric;
  double* cosine;
  double* texture = nullptr;
  double* normal = nullptr;
};

/// Writes rays first .. first + n - 1 (n <= 16): origins and directions (any non-zero length),
/// n x 3 row-major each. Called from several threads at once for disjoint ranges.
using RayGenerator = std::function<void(std::size_t first, std::size_t n, double* origins, double* directions)>;

/// Casts `count` rays (origins and directions row-major, count x 3 each; directions of any
/// non-zero length) from their origins forward (distance >= 0) and writes the first hit of each.
///
/// Embree traverses in single precision; the hit is then refined in double precision on the
/// triangle it found: with e1 = v1 - v0, e2 = v2 - v0, s = o - v0 and the unit direction d,
/// t = ((s x e1) . e2) / ((d x e2) . e1), b1 = ((d x e2) . s) / det, b2 = ((s x e1) . d) / det
/// (Moller-Trumbore), so o + t d lies on the triangle's plane to double round-off whatever the
/// single-precision error of the traversal. `threads` <= 0: one per hardware thread.
/// Throws std::invalid_argument for non-finite rays or zero directions (nothing is written then).
void cast_rays(const SceneGeometry& scene, const double* origins, const double* directions,
               std::size_t count, const RayHitBuffers& out, int threads = 0);

/// The same as cast_rays, but each ray is checked as it is copied into its packet rather than all
/// before the cast: the ray checked is the ray cast even if another thread writes to the arrays
/// meanwhile, and the arrays are read once. A bad ray is rethrown once every thread has stopped
/// (the buffers are then partly written).
void cast_rays_checked(const SceneGeometry& scene, const double* origins, const double* directions,
                       std::size_t count, const RayHitBuffers& out, int threads = 0);

/// The same for `count` rays made by `rays` while they are cast (no ray arrays in memory; e.g. the
/// view rays of an image). A non-finite or zero ray, or an exception of `rays`, is rethrown here
/// once every thread has stopped (the buffers are then partly written).
void cast_generated_rays(const SceneGeometry& scene, std::size_t count, const RayGenerator& rays,
                         const RayHitBuffers& out, int threads = 0);

}  // namespace rtsceres
