// AVX2 + FMA variant of the moments' row products (moment_rows.hpp; compiled with -mavx2 -mfma;
// called only where the Gram update runs its AVX2 variant, i.e. on CPUs that have both, see
// position_gram.cpp): four entries of a row per step, six multiply-adds each, the row's last
// partial step under a mask so that entries at and beyond its count stay untouched.
#include <immintrin.h>

#include "refinement/moment_rows.hpp"

namespace rtsceres::detail {
namespace {

/// Lanes 0 .. count - 1 set (count 0 .. 4).
inline __m256i lane_mask(std::size_t count) {
  return _mm256_setr_epi64x(count > 0 ? -1 : 0, count > 1 ? -1 : 0, count > 2 ? -1 : 0, count > 3 ? -1 : 0);
}

/// acc + the six products of (a_d, w_d), d = the four lanes at aw, with x.
inline __m256d products(const double* aw, std::size_t stride, const __m256d x[6], __m256d acc) {
  __m256d p = _mm256_mul_pd(_mm256_loadu_pd(aw), x[0]);
  __m256d q = _mm256_mul_pd(_mm256_loadu_pd(aw + stride), x[1]);
  p = _mm256_fmadd_pd(_mm256_loadu_pd(aw + 2 * stride), x[2], p);
  q = _mm256_fmadd_pd(_mm256_loadu_pd(aw + 3 * stride), x[3], q);
  p = _mm256_fmadd_pd(_mm256_loadu_pd(aw + 4 * stride), x[4], p);
  q = _mm256_fmadd_pd(_mm256_loadu_pd(aw + 5 * stride), x[5], q);
  return _mm256_add_pd(acc, _mm256_add_pd(p, q));
}

}  // namespace

void moment_rows_avx2(const double* aw, std::size_t stride, const double* x, const std::size_t* count,
                      double* const* row, std::size_t n) {
  for (std::size_t t = 0; t < n; ++t) {
    const __m256d xs[6] = {_mm256_broadcast_sd(x + 6 * t), _mm256_broadcast_sd(x + 6 * t + 1),
                           _mm256_broadcast_sd(x + 6 * t + 2), _mm256_broadcast_sd(x + 6 * t + 3),
                           _mm256_broadcast_sd(x + 6 * t + 4), _mm256_broadcast_sd(x + 6 * t + 5)};
    double* const out = row[t];
    const std::size_t c = count[t];
    std::size_t d = 0;
    for (; d + 4 <= c; d += 4) _mm256_storeu_pd(out + d, products(aw + d, stride, xs, _mm256_loadu_pd(out + d)));
    if (d < c) {
      const __m256i mask = lane_mask(c - d);
      _mm256_maskstore_pd(out + d, mask, products(aw + d, stride, xs, _mm256_maskload_pd(out + d, mask)));
    }
  }
}

}  // namespace rtsceres::detail
