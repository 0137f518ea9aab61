// AVX2 + FMA variant of the two-joint pose kernel (compiled with -mavx2 -mfma; called only on
// CPUs that have both, see pose_kernel.cpp): one pose row per 256-bit register, from the factored
// form of TwoJointWeights (12 multiply-adds a pose and 6 more shared four ways, against 24 of the
// bilinear form), and its own four-wide sine and cosine.
#include <cstdint>

#include <immintrin.h>

#include "kinematics/two_joint_kernel_loop.hpp"

namespace rtsceres::detail {
namespace {

/// sin and cos of four angles with the reduction and polynomials of sincos_block_fast, written
/// out with intrinsics: the quadrant comes from the low bits of the rounding sum (no conversion
/// to integers and back), and the range check is one compare. Returns the lanes outside
/// [-kFastSinCosMaxAbs, kFastSinCosMaxAbs] or NaN as all-ones.
inline __m256d sincos4(__m256d x, __m256d& s, __m256d& c) {
  const __m256d abs_mask = _mm256_castsi256_pd(_mm256_set1_epi64x(0x7fffffffffffffffLL));
  const __m256d sign_bit = _mm256_castsi256_pd(_mm256_set1_epi64x(static_cast<long long>(0x8000000000000000ULL)));
  const __m256d bad = _mm256_cmp_pd(_mm256_and_pd(x, abs_mask), _mm256_set1_pd(kFastSinCosMaxAbs), _CMP_NLE_UQ);
  // t = 1.5 * 2^52 + round(x 2 / pi) exactly (|x| <= 1e5): its low mantissa bits are the
  // quadrant j mod 4, two's complement for negative j.
  const __m256d round = _mm256_set1_pd(6755399441055744.0);
  const __m256d t = _mm256_fmadd_pd(x, _mm256_set1_pd(0.63661977236758134308), round);
  const __m256d j = _mm256_sub_pd(t, round);
  __m256d r = _mm256_fnmadd_pd(j, _mm256_set1_pd(1.5707963109016418457031250), x);
  r = _mm256_fnmadd_pd(j, _mm256_set1_pd(1.5893254712295857338e-08), r);
  r = _mm256_fnmadd_pd(j, _mm256_set1_pd(6.1232339957367658e-17), r);
  const __m256d z = _mm256_mul_pd(r, r);
  __m256d ps = _mm256_fmadd_pd(z, _mm256_set1_pd(1.58962301576546568060e-10), _mm256_set1_pd(-2.50507477628578072866e-8));
  ps = _mm256_fmadd_pd(z, ps, _mm256_set1_pd(2.75573136213857245213e-6));
  ps = _mm256_fmadd_pd(z, ps, _mm256_set1_pd(-1.98412698295895385996e-4));
  ps = _mm256_fmadd_pd(z, ps, _mm256_set1_pd(8.33333333332211858878e-3));
  ps = _mm256_fmadd_pd(z, ps, _mm256_set1_pd(-1.66666666666666307295e-1));
  const __m256d sr = _mm256_fmadd_pd(_mm256_mul_pd(r, z), ps, r);
  __m256d pc = _mm256_fmadd_pd(z, _mm256_set1_pd(-1.13585365213876817300e-11), _mm256_set1_pd(2.08757008419747316778e-9));
  pc = _mm256_fmadd_pd(z, pc, _mm256_set1_pd(-2.75573141792967388112e-7));
  pc = _mm256_fmadd_pd(z, pc, _mm256_set1_pd(2.48015872888517045348e-5));
  pc = _mm256_fmadd_pd(z, pc, _mm256_set1_pd(-1.38888888888730564116e-3));
  pc = _mm256_fmadd_pd(z, pc, _mm256_set1_pd(4.16666666666665929218e-2));
  const __m256d cr = _mm256_fmadd_pd(_mm256_mul_pd(z, z), pc, _mm256_fnmadd_pd(_mm256_set1_pd(0.5), z, _mm256_set1_pd(1.0)));
  const __m256i q = _mm256_castpd_si256(t);
  const __m256d swap = _mm256_castsi256_pd(_mm256_slli_epi64(q, 63));  // sign bit: q & 1
  const __m256d sv = _mm256_blendv_pd(sr, cr, swap), cv = _mm256_blendv_pd(cr, sr, swap);
  const __m256d s_sign = _mm256_and_pd(_mm256_castsi256_pd(_mm256_slli_epi64(q, 62)), sign_bit);  // q & 2
  const __m256d c_sign =
      _mm256_and_pd(_mm256_castsi256_pd(_mm256_slli_epi64(_mm256_add_epi64(q, _mm256_set1_epi64x(1)), 62)), sign_bit);
  s = _mm256_xor_pd(sv, s_sign);
  c = _mm256_xor_pd(cv, c_sign);
  return bad;
}

struct Avx2 {
  using Weights = const TwoJointWeights&;  // 27 rows: more than the 16 registers, so from L1

  /// sincos_block_fast by sincos4: four angles a step, a partial last step through a padded copy.
  static bool sincos_fast(const double* x, std::size_t n, double* s, double* c) {
    __m256d bad = _mm256_setzero_pd();
    std::size_t i = 0;
    for (; i + 4 <= n; i += 4) {
      __m256d si, ci;
      bad = _mm256_or_pd(bad, sincos4(_mm256_loadu_pd(x + i), si, ci));
      _mm256_storeu_pd(s + i, si);
      _mm256_storeu_pd(c + i, ci);
    }
    if (i < n) {
      alignas(32) double xs[4] = {0.0, 0.0, 0.0, 0.0}, ss[4], cs[4];
      for (std::size_t k = i; k < n; ++k) xs[k - i] = x[k];
      __m256d si, ci;
      bad = _mm256_or_pd(bad, sincos4(_mm256_load_pd(xs), si, ci));
      _mm256_store_pd(ss, si);
      _mm256_store_pd(cs, ci);
      for (std::size_t k = i; k < n; ++k) s[k] = ss[k - i], c[k] = cs[k - i];
    }
    return _mm256_movemask_pd(bad) == 0;
  }

  /// alpha_r, beta_r (r = 0, 1, 2; TwoJointWeights::k) of four poses from their cosines and sines.
  static inline void alpha_beta(const TwoJointWeights& W, __m256d C1, __m256d S1, __m256d C2, __m256d S2,
                                __m256d* alpha, __m256d* beta) {
    for (int r = 0; r < 3; ++r) {
      const auto& l = W.l01;
      const __m256d a0 = _mm256_fmadd_pd(C1, _mm256_set1_pd(l[0][r][0]),
                                         _mm256_fmadd_pd(S1, _mm256_set1_pd(l[1][r][0]), _mm256_set1_pd(l[2][r][0])));
      const __m256d a1 = _mm256_fmadd_pd(C1, _mm256_set1_pd(l[0][r][1]),
                                         _mm256_fmadd_pd(S1, _mm256_set1_pd(l[1][r][1]), _mm256_set1_pd(l[2][r][1])));
      alpha[r] = _mm256_fmadd_pd(a0, C2, _mm256_mul_pd(a1, S2));
      beta[r] = _mm256_fmsub_pd(a1, C2, _mm256_mul_pd(a0, S2));
    }
  }

  /// Row r of a pose: alpha_r C2_0 + beta_r C2_1 + (c1 K_0r + s1 K_1r + K_2r), 4 multiply-adds
  /// (the bilinear form in the nine W_ab takes 8).
  static inline __m256d row(const TwoJointWeights& W, int r, __m256d C1, __m256d S1, __m256d Alpha, __m256d Beta) {
    const __m256d t = _mm256_fmadd_pd(C1, _mm256_load_pd(W.k[r]),
                                      _mm256_fmadd_pd(S1, _mm256_load_pd(W.k[3 + r]), _mm256_load_pd(W.k[6 + r])));
    return _mm256_fmadd_pd(Alpha, _mm256_load_pd(W.c2[0]), _mm256_fmadd_pd(Beta, _mm256_load_pd(W.c2[1]), t));
  }

  /// One pose by the operations of block(), so that a pose has the same bits whichever writes it.
  static void pose(const TwoJointWeights& W, double c1, double s1, double c2, double s2, double* out) {
    const __m256d C1 = _mm256_set1_pd(c1), S1 = _mm256_set1_pd(s1);
    __m256d alpha[3], beta[3];
    alpha_beta(W, C1, S1, _mm256_set1_pd(c2), _mm256_set1_pd(s2), alpha, beta);
    for (int r = 0; r < 3; ++r) _mm256_storeu_pd(out + 4 * r, row(W, r, C1, S1, alpha[r], beta[r]));
    _mm256_storeu_pd(out + 12, _mm256_set_pd(1.0, 0.0, 0.0, 0.0));
  }

  /// How poses() writes a row: ordinary stores, or non-temporal ones straight from the registers,
  /// 32 bytes at a time (`out` 32-byte aligned) or in 32-byte chunks across rows (`out` 16-byte
  /// aligned, shifted_rows).
  enum class Stores { cached, stream32, stream16 };

  /// The rows of `count` >= 1 poses (alpha, beta in `al`, `be`) streamed to `out` 16 bytes past a
  /// 32-byte boundary, as numpy's large arrays are (malloc aligns them to 16): in 32-byte aligned
  /// chunks that straddle the rows, a row's upper half with the next row's lower half (the
  /// constant last row's (0, 1) with the next pose's first row), each made by one lane permute,
  /// so a pose takes four aligned stores instead of eight 16-byte halves; only the block's first
  /// and last 16 bytes are single halves. The rows are those of poses(), so the same bits.
  static void shifted_rows(const TwoJointWeights& W, const double* c1, const double* s1,
                           const double (*al)[kPosesPerBlock], const double (*be)[kPosesPerBlock], std::size_t count,
                           double* out) {
    const __m256d last_row = _mm256_set_pd(1.0, 0.0, 0.0, 0.0);
    const __m256d c20 = _mm256_load_pd(W.c2[0]), c21 = _mm256_load_pd(W.c2[1]);
    for (std::size_t i = 0; i < count; ++i) {
      const __m256d C1 = _mm256_broadcast_sd(c1 + i), S1 = _mm256_broadcast_sd(s1 + i);
      __m256d R[3];
      for (int r = 0; r < 3; ++r) {
        const __m256d t = _mm256_fmadd_pd(C1, _mm256_load_pd(W.k[r]),
                                          _mm256_fmadd_pd(S1, _mm256_load_pd(W.k[3 + r]), _mm256_load_pd(W.k[6 + r])));
        R[r] = _mm256_fmadd_pd(_mm256_broadcast_sd(al[r] + i), c20,
                               _mm256_fmadd_pd(_mm256_broadcast_sd(be[r] + i), c21, t));
      }
      double* a = out + 16 * i;   // 16 bytes past a 32-byte boundary: a - 2 and a + 2 are on one
      if (i == 0)
        _mm_stream_pd(a, _mm256_castpd256_pd128(R[0]));
      else
        _mm256_stream_pd(a - 2, _mm256_permute2f128_pd(last_row, R[0], 0x21));   // (0, 1 | row 0 low)
      _mm256_stream_pd(a + 2, _mm256_permute2f128_pd(R[0], R[1], 0x21));        // row 0 high | row 1 low
      _mm256_stream_pd(a + 6, _mm256_permute2f128_pd(R[1], R[2], 0x21));        // row 1 high | row 2 low
      _mm256_stream_pd(a + 10, _mm256_permute2f128_pd(R[2], R[2], 0x81));       // row 2 high | 0, 0
    }
    _mm_stream_pd(out + 16 * (count - 1) + 14, _mm256_extractf128_pd(last_row, 1));   // the last (0, 1)
  }

  /// The rows of `count` poses (alpha, beta in `al`, `be`) two poses at a time, each constant row
  /// loaded once for both, written by ordinary stores or 32-byte non-temporal ones.
  template <Stores kStores>
  static void paired_rows(const TwoJointWeights& W, const double* c1, const double* s1,
                          const double (*al)[kPosesPerBlock], const double (*be)[kPosesPerBlock], std::size_t count,
                          double* out) {
    static_assert(kStores != Stores::stream16, "16-byte-aligned outputs take shifted_rows");
    auto store = [&](double* dst, __m256d v) {
      if constexpr (kStores == Stores::stream32)
        _mm256_stream_pd(dst, v);
      else
        _mm256_storeu_pd(dst, v);
    };
    const __m256d last_row = _mm256_set_pd(1.0, 0.0, 0.0, 0.0);
    const __m256d c20 = _mm256_load_pd(W.c2[0]), c21 = _mm256_load_pd(W.c2[1]);
    std::size_t i = 0;
    for (; i + 2 <= count; i += 2) {
      const __m256d C1a = _mm256_broadcast_sd(c1 + i), S1a = _mm256_broadcast_sd(s1 + i);
      const __m256d C1b = _mm256_broadcast_sd(c1 + i + 1), S1b = _mm256_broadcast_sd(s1 + i + 1);
      double* a = out + 16 * i;
      double* b = a + 16;
      for (int r = 0; r < 3; ++r) {
        const __m256d k0 = _mm256_load_pd(W.k[r]), k1 = _mm256_load_pd(W.k[3 + r]), k2 = _mm256_load_pd(W.k[6 + r]);
        const __m256d ta = _mm256_fmadd_pd(C1a, k0, _mm256_fmadd_pd(S1a, k1, k2));
        const __m256d tb = _mm256_fmadd_pd(C1b, k0, _mm256_fmadd_pd(S1b, k1, k2));
        store(a + 4 * r, _mm256_fmadd_pd(_mm256_broadcast_sd(al[r] + i), c20,
                                         _mm256_fmadd_pd(_mm256_broadcast_sd(be[r] + i), c21, ta)));
        store(b + 4 * r, _mm256_fmadd_pd(_mm256_broadcast_sd(al[r] + i + 1), c20,
                                         _mm256_fmadd_pd(_mm256_broadcast_sd(be[r] + i + 1), c21, tb)));
      }
      store(a + 12, last_row);
      store(b + 12, last_row);
    }
    if (i < count) {
      const __m256d C1 = _mm256_broadcast_sd(c1 + i), S1 = _mm256_broadcast_sd(s1 + i);
      double* a = out + 16 * i;
      for (int r = 0; r < 3; ++r)
        store(a + 4 * r, row(W, r, C1, S1, _mm256_broadcast_sd(al[r] + i), _mm256_broadcast_sd(be[r] + i)));
      store(a + 12, last_row);
    }
  }

  /// alpha, beta of a block's poses four at a time (a partial last step through padded copies),
  /// then the rows (paired_rows, or shifted_rows for a 16-byte-aligned stream).
  template <Stores kStores>
  static void poses(const TwoJointWeights& W, const double* c1, const double* s1, const double* c2, const double* s2,
                    std::size_t count, double* out) {
    alignas(32) double al[3][kPosesPerBlock], be[3][kPosesPerBlock];
    std::size_t i = 0;
    auto soa = [&](std::size_t at, __m256d C1, __m256d S1, __m256d C2, __m256d S2) {
      __m256d alpha[3], beta[3];
      alpha_beta(W, C1, S1, C2, S2, alpha, beta);
      for (int r = 0; r < 3; ++r) {
        _mm256_store_pd(al[r] + at, alpha[r]);
        _mm256_store_pd(be[r] + at, beta[r]);
      }
    };
    for (; i + 4 <= count; i += 4)
      soa(i, _mm256_loadu_pd(c1 + i), _mm256_loadu_pd(s1 + i), _mm256_loadu_pd(c2 + i), _mm256_loadu_pd(s2 + i));
    if (i < count) {
      alignas(32) double pad[4][4] = {};
      for (std::size_t k = i; k < count; ++k)
        pad[0][k - i] = c1[k], pad[1][k - i] = s1[k], pad[2][k - i] = c2[k], pad[3][k - i] = s2[k];
      soa(i, _mm256_load_pd(pad[0]), _mm256_load_pd(pad[1]), _mm256_load_pd(pad[2]), _mm256_load_pd(pad[3]));
    }
    if (count == 0) return;
    if constexpr (kStores == Stores::stream16)
      shifted_rows(W, c1, s1, al, be, count, out);
    else
      paired_rows<kStores>(W, c1, s1, al, be, count, out);
  }

  static bool block(const TwoJointWeights& W, const double* c1, const double* s1, const double* c2, const double* s2,
                    std::size_t count, double* out, bool streaming) {
    const auto address = reinterpret_cast<std::uintptr_t>(out);
    if (!streaming)
      poses<Stores::cached>(W, c1, s1, c2, s2, count, out);
    else if ((address & 31) == 0)
      poses<Stores::stream32>(W, c1, s1, c2, s2, count, out);
    else if ((address & 15) == 0)
      poses<Stores::stream16>(W, c1, s1, c2, s2, count, out);
    else {
      // 8 bytes off a 16-byte boundary: computed into a scratch block, then streamed from it.
      alignas(64) double scratch[16 * kPosesPerBlock];
      poses<Stores::cached>(W, c1, s1, c2, s2, count, scratch);
      stream(out, scratch, 16 * count);
    }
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
