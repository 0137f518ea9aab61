// The inner loop of the refinement's normal equations from moments (position_gram.cpp): rows of
// a tool's sums, each entry the dot product of an affine column's (a, w) with one 6-vector of
// the row. Types shared by the instruction-set variants (position_gram.cpp's portable loop,
// moment_rows_avx2.cpp) and the choice between them. Internal to the library.
#pragma once

#include <cstddef>

namespace rtsceres::detail {

/// Components of an affine column's (a, w) and of a row's x: a . x_a + w . x_w.
constexpr std::size_t kMomentComponents = 6;

/// For each row t < n: row[t][d] += sum_i aw[i * stride + d] x[6 t + i] for d < count[t]. aw holds
/// (a_d, w_d) by component (6 x stride, row-major, stride >= every count, rounded up to a
/// multiple of 4 with zeros beyond the columns); row[t][d] for d >= count[t] is neither read
/// for its value nor written.
using MomentRowsKernel = void (*)(const double* aw, std::size_t stride, const double* x, const std::size_t* count,
                                  double* const* row, std::size_t n);

#if defined(RTSCERES_X86_KERNELS)
void moment_rows_avx2(const double* aw, std::size_t stride, const double* x, const std::size_t* count,
                      double* const* row, std::size_t n);
#endif

}  // namespace rtsceres::detail
