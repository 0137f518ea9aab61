// Sine and cosine of many angles at once, written so the compiler vectorises the loop
// (glibc's sin/cos are scalar calls). Internal to the batched kinematics.
//
// Internal linkage on purpose: the pose kernels include this header in translation units
// compiled for different instruction sets (pose_kernel_*.cpp). An inline function with external
// linkage would be merged by the linker into one copy, possibly an AVX-512 one, which then runs
// on every CPU; a static function stays in the translation unit and instruction set it was
// compiled for.
#pragma once

#include <cmath>
#include <cstddef>

namespace rtsceres::detail {

/// Beyond this |x| the three-part reduction constant loses exactness; such angles (far outside
/// any instrument's range) take the libm path.
constexpr double kFastSinCosMaxAbs = 1e5;

/// s[i] = sin(x[i]), c[i] = cos(x[i]) for |x[i]| <= kFastSinCosMaxAbs, to within 2 ulp of the
/// correctly rounded values (checked against libm in the tests). Cody-Waite reduction by pi/2
/// with a three-part constant, then the minimax polynomials of Cephes on [-pi/4, pi/4]. Returns
/// false if some x[i] lies outside that range or is NaN: their s[i], c[i] are then meaningless
/// (sincos_block computes them by libm). One vectorised pass, the range check included.
static inline bool sincos_block_fast(const double* x, std::size_t n, double* s, double* c) {
  constexpr double kTwoOverPi = 0.63661977236758134308;
  // pi/2 = kP1 + kP2 + kP3, kP1 and kP2 with trailing zero bits so j * kP1, j * kP2 are exact.
  constexpr double kP1 = 1.5707963109016418457031250;
  constexpr double kP2 = 1.5893254712295857338e-08;
  constexpr double kP3 = 6.1232339957367658e-17;
  // Adding and subtracting 1.5 * 2^52 rounds to the nearest integer (round-to-nearest mode),
  // branch-free and vectorisable, unlike a call to nearbyint on baseline x86-64.
  constexpr double kRound = 6755399441055744.0;
  // Bitwise, not short-circuit, so that the loop stays vectorised (NaN fails both comparisons).
  int slow = 0;
  for (std::size_t i = 0; i < n; ++i) {
    slow |= static_cast<int>(x[i] > kFastSinCosMaxAbs) | static_cast<int>(x[i] < -kFastSinCosMaxAbs) |
            static_cast<int>(x[i] != x[i]);
    const double j = (x[i] * kTwoOverPi + kRound) - kRound;
    const double r = ((x[i] - j * kP1) - j * kP2) - j * kP3;
    const double z = r * r;
    const double sr =
        r + r * z *
                (-1.66666666666666307295e-1 +
                 z * (8.33333333332211858878e-3 +
                      z * (-1.98412698295895385996e-4 +
                           z * (2.75573136213857245213e-6 + z * (-2.50507477628578072866e-8 + z * 1.58962301576546568060e-10)))));
    const double cr =
        1.0 - 0.5 * z +
        z * z *
            (4.16666666666665929218e-2 +
             z * (-1.38888888888730564116e-3 +
                  z * (2.48015872888517045348e-5 +
                       z * (-2.75573141792967388112e-7 + z * (2.08757008419747316778e-9 + z * -1.13585365213876817300e-11)))));
    const int q = static_cast<int>(j) & 3;  // quadrant: sin(r + q pi/2), cos(r + q pi/2)
    const double sv = (q & 1) ? cr : sr;
    const double cv = (q & 1) ? sr : cr;
    s[i] = (q & 2) ? -sv : sv;
    c[i] = ((q + 1) & 2) ? -cv : cv;
  }
  return slow == 0;
}

/// libm's s[i], c[i] for the angles beyond the fast reduction (and NaN), the others untouched:
/// what a fast pass that returned false leaves to do.
static inline void sincos_fix_out_of_range(const double* x, std::size_t n, double* s, double* c) {
  for (std::size_t i = 0; i < n; ++i) {
    if (!(x[i] <= kFastSinCosMaxAbs && x[i] >= -kFastSinCosMaxAbs)) {  // also NaN; no std::abs (see above)
      s[i] = std::sin(x[i]);
      c[i] = std::cos(x[i]);
    }
  }
}

/// sincos_block_fast, then libm for the angles outside its range (and NaN): every s[i], c[i].
static inline void sincos_block(const double* x, std::size_t n, double* s, double* c) {
  if (sincos_block_fast(x, n, s, c)) return;
  sincos_fix_out_of_range(x, n, s, c);
}

}  // namespace rtsceres::detail
