// The per-lane work of a ray packet in double precision, one array per component (structure of
// arrays): checking and normalising the rays before Embree traverses them, and refining the hits
// it found. The inner loops of every exact cast (cast_rays, cast_pixel_rays, the pixel centres of
// render_grey). Types shared by the instruction-set variants (ray_lanes_{generic,avx2}.cpp) and
// their choice (ray_lanes.cpp). Internal to the library.
#pragma once

#include <cstddef>

namespace rtsceres::detail {

/// The inputs of the refinement of `lanes` rays and the triangles Embree found for them, one
/// array per component: ray origin o and unit direction d; the triangle's first vertex v0 and
/// edges e1 = v1 - v0, e2 = v2 - v0; Embree's single-precision distance and barycentrics (t, u, v).
struct LaneInputs {
  const double *ox, *oy, *oz, *dx, *dy, *dz;
  const double *v0x, *v0y, *v0z, *e1x, *e1y, *e1z, *e2x, *e2y, *e2z;
  const float *t, *u, *v;
};

/// The most lanes a kernel takes at once: the widest packet (AVX-512's 16 rays).
constexpr std::size_t kMaxLanes = 16;

/// The lane kernels of one instruction set. `lanes` is a multiple of 4, at most kMaxLanes. `rays` holds
/// `lanes` rays as six consecutive arrays of `lanes` doubles: ox, oy, oz, dx, dy, dz.
struct LaneKernels {
  /// Whether every ray is finite with a non-zero direction.
  bool (*valid)(const double* rays, std::size_t lanes);
  /// Scales the directions (rays + 3 lanes ..) to unit length, d * (1 / sqrt(dx^2 + dy^2 + dz^2))
  /// summed in this order; returns false (and changes nothing) if a squared length leaves the
  /// double range, for which the caller scales first.
  bool (*normalise)(double* rays, std::size_t lanes);
  /// n doubles rounded to single precision (the rays Embree traverses).
  void (*to_float)(const double* in, std::size_t n, float* out);
  /// Moller-Trumbore in double precision for each lane: with p = d x e2, det = p . e1,
  /// s = o - v0, q = s x e1: t = max(0, (q . e2) / det), b1 = (p . s) / det, b2 = (q . d) / det,
  /// or Embree's (t, u, v) for a ray grazing the plane (det^2 <= 1e-28 |e1|^2 |e2|^2:
  /// |det| <= 1e-14 |e1| |e2|, no square roots).
  void (*refine)(const LaneInputs& in, std::size_t lanes, double* t, double* b1, double* b2);
};
// Every variant does the same operations in the same order, without fused multiply-adds, so all
// give the same bits.

extern const LaneKernels kGenericLaneKernels;
#if defined(RTSCERES_X86_KERNELS)
/// The AVX2 kernels (ray_lanes_avx2.cpp), for CPUs that run AVX2 only.
const LaneKernels& avx2_lane_kernels();
#endif

/// The variant for this CPU (AVX2 where it runs, else generic), chosen once.
const LaneKernels& selected_lane_kernels();

}  // namespace rtsceres::detail
