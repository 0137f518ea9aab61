// The refinement of a packet's hits, four lanes at a time (AVX2): the operations of
// refine_lanes_generic in the same order, each on four doubles, no fused multiply-adds, so the
// bits are the same (lane_refinement.hpp). Compiled with -mavx2 and called only on CPUs that run
// it; it defines nothing with external linkage but its entry point.
#include <immintrin.h>

#include "rendering/lane_refinement.hpp"

namespace rtsceres::detail {
namespace {

inline __m256d mul(__m256d a, __m256d b) { return _mm256_mul_pd(a, b); }
inline __m256d sub(__m256d a, __m256d b) { return _mm256_sub_pd(a, b); }
// a . b = ax bx + ay by + az bz, summed left to right as the generic variant does.
inline __m256d dot(__m256d ax, __m256d ay, __m256d az, __m256d bx, __m256d by, __m256d bz) {
  return _mm256_add_pd(_mm256_add_pd(mul(ax, bx), mul(ay, by)), mul(az, bz));
}

}  // namespace

void refine_lanes_avx2(const LaneInputs& in, std::size_t lanes, double* t, double* b1, double* b2) {
  const __m256d one = _mm256_set1_pd(1.0), zero = _mm256_setzero_pd(), graze = _mm256_set1_pd(1e-28);
  for (std::size_t k = 0; k < lanes; k += 4) {
    const __m256d dx = _mm256_loadu_pd(in.dx + k), dy = _mm256_loadu_pd(in.dy + k), dz = _mm256_loadu_pd(in.dz + k);
    const __m256d e1x = _mm256_loadu_pd(in.e1x + k), e1y = _mm256_loadu_pd(in.e1y + k),
                  e1z = _mm256_loadu_pd(in.e1z + k);
    const __m256d e2x = _mm256_loadu_pd(in.e2x + k), e2y = _mm256_loadu_pd(in.e2y + k),
                  e2z = _mm256_loadu_pd(in.e2z + k);
    const __m256d px = sub(mul(dy, e2z), mul(dz, e2y)), py = sub(mul(dz, e2x), mul(dx, e2z)),
                  pz = sub(mul(dx, e2y), mul(dy, e2x));
    const __m256d det = dot(px, py, pz, e1x, e1y, e1z);
    const __m256d bound = mul(mul(graze, dot(e1x, e1y, e1z, e1x, e1y, e1z)), dot(e2x, e2y, e2z, e2x, e2y, e2z));
    const __m256d steep = _mm256_cmp_pd(mul(det, det), bound, _CMP_GT_OQ);   // not grazing
    const __m256d sx = sub(_mm256_loadu_pd(in.ox + k), _mm256_loadu_pd(in.v0x + k));
    const __m256d sy = sub(_mm256_loadu_pd(in.oy + k), _mm256_loadu_pd(in.v0y + k));
    const __m256d sz = sub(_mm256_loadu_pd(in.oz + k), _mm256_loadu_pd(in.v0z + k));
    const __m256d qx = sub(mul(sy, e1z), mul(sz, e1y)), qy = sub(mul(sz, e1x), mul(sx, e1z)),
                  qz = sub(mul(sx, e1y), mul(sy, e1x));
    const __m256d inv_det = _mm256_div_pd(one, _mm256_blendv_pd(one, det, steep));
    // max(along, 0) is along > 0 ? along : 0, as the generic variant's (0 for NaN).
    const __m256d along = _mm256_max_pd(mul(dot(qx, qy, qz, e2x, e2y, e2z), inv_det), zero);
    const __m256d u1 = mul(dot(px, py, pz, sx, sy, sz), inv_det);
    const __m256d u2 = mul(dot(qx, qy, qz, dx, dy, dz), inv_det);
    const __m256d tf = _mm256_cvtps_pd(_mm_loadu_ps(in.t + k)), uf = _mm256_cvtps_pd(_mm_loadu_ps(in.u + k)),
                  vf = _mm256_cvtps_pd(_mm_loadu_ps(in.v + k));
    _mm256_storeu_pd(t + k, _mm256_blendv_pd(tf, along, steep));
    _mm256_storeu_pd(b1 + k, _mm256_blendv_pd(uf, u1, steep));
    _mm256_storeu_pd(b2 + k, _mm256_blendv_pd(vf, u2, steep));
  }
}

}  // namespace rtsceres::detail
