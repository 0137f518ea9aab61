// AVX2 + FMA variant of the two-joint pose kernel (compiled with -mavx2 -mfma; called only on
// CPUs that have both, see pose_kernel.cpp): one pose row per 256-bit register.
#include <cstdint>

#include <immintrin.h>

#include "kinematics/two_joint_kernel_loop.hpp"

namespace rtsceres::detail {
namespace {

struct Avx2 {
  using Weights = const TwoJointWeights&;  // 27 rows: more than the 16 registers, so from L1

  /// Row r of a pose: c1 (W_0 c2 + W_1 s2 + W_2) + s1 (W_3 c2 + W_4 s2 + W_5) + (W_6 c2 + W_7 s2 + W_8).
  static inline __m256d row(const TwoJointWeights& W, int r, __m256d C1, __m256d S1, __m256d C2, __m256d S2) {
    auto w = [&](int k) { return _mm256_load_pd(&W.w[k][4 * r]); };
    const __m256d p = _mm256_fmadd_pd(w(0), C2, _mm256_fmadd_pd(w(1), S2, w(2)));
    const __m256d q = _mm256_fmadd_pd(w(3), C2, _mm256_fmadd_pd(w(4), S2, w(5)));
    const __m256d t = _mm256_fmadd_pd(w(6), C2, _mm256_fmadd_pd(w(7), S2, w(8)));
    return _mm256_fmadd_pd(C1, p, _mm256_fmadd_pd(S1, q, t));
  }

  static void pose(const TwoJointWeights& W, double c1, double s1, double c2, double s2, double* out) {
    const __m256d C1 = _mm256_set1_pd(c1), S1 = _mm256_set1_pd(s1);
    const __m256d C2 = _mm256_set1_pd(c2), S2 = _mm256_set1_pd(s2);
    for (int r = 0; r < 3; ++r) _mm256_storeu_pd(out + 4 * r, row(W, r, C1, S1, C2, S2));
    _mm256_storeu_pd(out + 12, _mm256_set_pd(1.0, 0.0, 0.0, 0.0));
  }

  /// Two poses at a time, each weight row loaded once for both (the rows are re-read from L1 for
  /// every pose otherwise: 27 loads a pose, about as many as its multiply-adds), the same
  /// operations per pose as pose(). With `streaming`, non-temporal stores straight from the
  /// registers where `out` is 32-byte aligned (else false: the loop streams through its scratch).
  template <bool kStream>
  static void pairs(const TwoJointWeights& W, const double* c1, const double* s1, const double* c2, const double* s2,
                    std::size_t count, double* out) {
    auto store = [&](double* dst, __m256d v) {
      if constexpr (kStream)
        _mm256_stream_pd(dst, v);
      else
        _mm256_storeu_pd(dst, v);
    };
    const __m256d last_row = _mm256_set_pd(1.0, 0.0, 0.0, 0.0);
    std::size_t i = 0;
    for (; i + 2 <= count; i += 2) {
      const __m256d C1a = _mm256_broadcast_sd(c1 + i), S1a = _mm256_broadcast_sd(s1 + i);
      const __m256d C2a = _mm256_broadcast_sd(c2 + i), S2a = _mm256_broadcast_sd(s2 + i);
      const __m256d C1b = _mm256_broadcast_sd(c1 + i + 1), S1b = _mm256_broadcast_sd(s1 + i + 1);
      const __m256d C2b = _mm256_broadcast_sd(c2 + i + 1), S2b = _mm256_broadcast_sd(s2 + i + 1);
      double* a = out + 16 * i;
      double* b = a + 16;
      for (int r = 0; r < 3; ++r) {
        const __m256d w0 = _mm256_load_pd(&W.w[0][4 * r]), w1 = _mm256_load_pd(&W.w[1][4 * r]);
        const __m256d w2 = _mm256_load_pd(&W.w[2][4 * r]);
        const __m256d pa = _mm256_fmadd_pd(w0, C2a, _mm256_fmadd_pd(w1, S2a, w2));
        const __m256d pb = _mm256_fmadd_pd(w0, C2b, _mm256_fmadd_pd(w1, S2b, w2));
        const __m256d w3 = _mm256_load_pd(&W.w[3][4 * r]), w4 = _mm256_load_pd(&W.w[4][4 * r]);
        const __m256d w5 = _mm256_load_pd(&W.w[5][4 * r]);
        const __m256d qa = _mm256_fmadd_pd(w3, C2a, _mm256_fmadd_pd(w4, S2a, w5));
        const __m256d qb = _mm256_fmadd_pd(w3, C2b, _mm256_fmadd_pd(w4, S2b, w5));
        const __m256d w6 = _mm256_load_pd(&W.w[6][4 * r]), w7 = _mm256_load_pd(&W.w[7][4 * r]);
        const __m256d w8 = _mm256_load_pd(&W.w[8][4 * r]);
        const __m256d ta = _mm256_fmadd_pd(w6, C2a, _mm256_fmadd_pd(w7, S2a, w8));
        const __m256d tb = _mm256_fmadd_pd(w6, C2b, _mm256_fmadd_pd(w7, S2b, w8));
        store(a + 4 * r, _mm256_fmadd_pd(C1a, pa, _mm256_fmadd_pd(S1a, qa, ta)));
        store(b + 4 * r, _mm256_fmadd_pd(C1b, pb, _mm256_fmadd_pd(S1b, qb, tb)));
      }
      store(a + 12, last_row);
      store(b + 12, last_row);
    }
    if (i < count) {
      const __m256d C1 = _mm256_broadcast_sd(c1 + i), S1 = _mm256_broadcast_sd(s1 + i);
      const __m256d C2 = _mm256_broadcast_sd(c2 + i), S2 = _mm256_broadcast_sd(s2 + i);
      double* a = out + 16 * i;
      for (int r = 0; r < 3; ++r) store(a + 4 * r, row(W, r, C1, S1, C2, S2));
      store(a + 12, last_row);
    }
  }

  static bool block(const TwoJointWeights& W, const double* c1, const double* s1, const double* c2, const double* s2,
                    std::size_t count, double* out, bool streaming) {
    if (!streaming) {
      pairs<false>(W, c1, s1, c2, s2, count, out);
      return true;
    }
    if ((reinterpret_cast<std::uintptr_t>(out) & 31) != 0) return false;
    pairs<true>(W, c1, s1, c2, s2, count, out);
    return true;
  }

  static constexpr bool kCanStream = true;
  static void stream(double* dst, const double* src, std::size_t count) {
    std::size_t k = 0;
    for (; k < count && (reinterpret_cast<std::uintptr_t>(dst + k) & 31) != 0; ++k) dst[k] = src[k];
    for (; k + 4 <= count; k += 4) _mm256_stream_pd(dst + k, _mm256_loadu_pd(src + k));
    for (; k < count; ++k) dst[k] = src[k];
  }
  static void fence() { _mm_sfence(); }
};

}  // namespace

std::size_t two_joint_poses_avx2(const TwoJointWeights& weights, const TwoJointBatch& batch) {
  return run_two_joint_poses<Avx2>(weights, batch);
}

}  // namespace rtsceres::detail
