// The double-precision refinement of a packet's hits, lane by lane (structure of arrays): the
// inner loop of every exact cast (cast_rays, cast_pixel_rays, the pixel centres of render_grey).
// Types shared by the instruction-set variants (lane_refinement_{generic,avx2}.cpp) and their
// choice (lane_refinement.cpp). Internal to the library.
#pragma once

#include <cstddef>

namespace rtsceres::detail {

/// The inputs of `lanes` rays and the triangles Embree found for them, one array per component:
/// ray origin o and unit direction d; the triangle's first vertex v0 and edges e1 = v1 - v0,
/// e2 = v2 - v0; Embree's single-precision distance and barycentrics (t, u, v).
struct LaneInputs {
  const double *ox, *oy, *oz, *dx, *dy, *dz;
  const double *v0x, *v0y, *v0z, *e1x, *e1y, *e1z, *e2x, *e2y, *e2z;
  const float *t, *u, *v;
};

/// Moller-Trumbore in double precision for each lane i < lanes (a multiple of 4): with
/// p = d x e2, det = p . e1, s = o - v0, q = s x e1: t = max(0, (q . e2) / det),
/// b1 = (p . s) / det, b2 = (q . d) / det, or Embree's (t, u, v) for a ray grazing the plane
/// (det^2 <= 1e-28 |e1|^2 |e2|^2: |det| <= 1e-14 |e1| |e2|, no square roots). Every variant does
/// these operations in this order, without fused multiply-adds, so all give the same bits.
using LaneRefinement = void (*)(const LaneInputs& in, std::size_t lanes, double* t, double* b1, double* b2);

void refine_lanes_generic(const LaneInputs& in, std::size_t lanes, double* t, double* b1, double* b2);
#if defined(RTSCERES_X86_KERNELS)
void refine_lanes_avx2(const LaneInputs& in, std::size_t lanes, double* t, double* b1, double* b2);
#endif

/// The variant for this CPU (AVX2 where it runs, else generic), chosen once.
LaneRefinement selected_lane_refinement();

}  // namespace rtsceres::detail
