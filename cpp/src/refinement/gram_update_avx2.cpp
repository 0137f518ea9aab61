// AVX2 + FMA variant of the Gram rank update (compiled with -mavx2 -mfma -ffp-contract=fast;
// called only on CPUs that have both, see pose_kernel.cpp). G is updated in 4 x 4 tiles of its
// lower triangle, each held in registers over the whole batch of rows: one load and store of G
// per batch instead of one per sweep of 4 rows, and no scalar remainder of the triangle's short
// rows. Every entry is still sum_r B[r][i] B[r][j], summed in row order.
#include <immintrin.h>

#include <cstdint>

#include "refinement/gram_update.hpp"
#include "refinement/gram_update_loop.hpp"

namespace rtsceres::detail {
namespace {

/// Lanes 0 .. count - 1 set (count 1 .. 4).
inline __m256i lane_mask(std::size_t count) {
  return _mm256_setr_epi64x(count > 0 ? -1 : 0, count > 1 ? -1 : 0, count > 2 ? -1 : 0, count > 3 ? -1 : 0);
}

/// Adds `acc` to row i of G in columns J .. J + width - 1, those in the lower triangle (j <= i).
inline void add_tile_row(std::size_t m, std::size_t i, std::size_t J, std::size_t width, __m256d acc, double* G) {
  double* g = G + i * m + J;
  if (width == 4 && J + 3 <= i) {  // the whole tile row lies in the lower triangle
    _mm256_storeu_pd(g, _mm256_add_pd(_mm256_loadu_pd(g), acc));
    return;
  }
  alignas(32) double lanes[4];
  _mm256_store_pd(lanes, acc);
  for (std::size_t t = 0; t < width && J + t <= i; ++t) g[t] += lanes[t];
}

/// Columns J .. J + 3 of row r of B (`width` of them inside the row, the others 0).
template <bool kFull>
inline __m256d columns(const double* row, std::size_t J, __m256i mask) {
  if constexpr (kFull)
    return _mm256_loadu_pd(row + J);
  else
    return _mm256_maskload_pd(row + J, mask);
}

/// The tiles (I, J) and, with kPair, (I, J + 4) over every row: NI (<= 4) rows of G, each with
/// its own sums (8 with a pair: enough to cover the latency of the multiply-adds), each
/// broadcast of B[r][I + k] used by both tiles. The sums stay in registers across the rows.
template <int NI, bool kPair, bool kFull0, bool kFull1>
void tiles(const double* B, std::size_t rows, std::size_t m, std::size_t I, std::size_t J, double* G) {
  const std::size_t w0 = m - J < 4 ? m - J : 4;
  const std::size_t w1 = kPair ? (m - J - 4 < 4 ? m - J - 4 : 4) : 0;
  const __m256i mask0 = lane_mask(w0), mask1 = lane_mask(kPair ? w1 : 1);
  __m256d a0 = _mm256_setzero_pd(), a1 = a0, a2 = a0, a3 = a0, b0 = a0, b1 = a0, b2 = a0, b3 = a0;
  for (std::size_t r = 0; r < rows; ++r) {
    const double* row = B + r * m;
    const __m256d x0 = columns<kFull0>(row, J, mask0);
    const __m256d x1 = kPair ? columns<kFull1>(row, J + 4, mask1) : x0;
    __m256d y = _mm256_broadcast_sd(row + I);
    a0 = _mm256_fmadd_pd(y, x0, a0);
    if (kPair) b0 = _mm256_fmadd_pd(y, x1, b0);
    if (NI > 1) {
      y = _mm256_broadcast_sd(row + I + 1);
      a1 = _mm256_fmadd_pd(y, x0, a1);
      if (kPair) b1 = _mm256_fmadd_pd(y, x1, b1);
    }
    if (NI > 2) {
      y = _mm256_broadcast_sd(row + I + 2);
      a2 = _mm256_fmadd_pd(y, x0, a2);
      if (kPair) b2 = _mm256_fmadd_pd(y, x1, b2);
    }
    if (NI > 3) {
      y = _mm256_broadcast_sd(row + I + 3);
      a3 = _mm256_fmadd_pd(y, x0, a3);
      if (kPair) b3 = _mm256_fmadd_pd(y, x1, b3);
    }
  }
  const __m256d a[4] = {a0, a1, a2, a3}, b[4] = {b0, b1, b2, b3};
  for (int k = 0; k < NI; ++k) {
    add_tile_row(m, I + k, J, w0, a[k], G);
    if (kPair) add_tile_row(m, I + k, J + 4, w1, b[k], G);
  }
}

/// Tile row I (NI rows of G) against every column tile J <= I, two at a time.
template <int NI>
void tile_row(const double* B, std::size_t rows, std::size_t m, std::size_t I, double* G) {
  for (std::size_t J = 0; J <= I; J += 8) {
    const bool full0 = m - J >= 4;
    if (J + 4 <= I) {  // tile J + 4 is in the lower triangle too
      if (m - J - 4 >= 4)
        tiles<NI, true, true, true>(B, rows, m, I, J, G);
      else
        tiles<NI, true, true, false>(B, rows, m, I, J, G);
    } else if (full0) {
      tiles<NI, false, true, true>(B, rows, m, I, J, G);
    } else {
      tiles<NI, false, false, true>(B, rows, m, I, J, G);
    }
  }
}

}  // namespace

void gram_update_avx2(const double* B, std::size_t rows, std::size_t m, double* G) {
  if (rows < 4) {  // too few rows to pay for the tiles' set-up
    run_gram_update(B, rows, m, G);
    return;
  }
  for (std::size_t I = 0; I < m; I += 4) {
    switch (m - I < 4 ? m - I : 4) {
      case 1: tile_row<1>(B, rows, m, I, G); break;
      case 2: tile_row<2>(B, rows, m, I, G); break;
      case 3: tile_row<3>(B, rows, m, I, G); break;
      default: tile_row<4>(B, rows, m, I, G); break;
    }
  }
}

}  // namespace rtsceres::detail
