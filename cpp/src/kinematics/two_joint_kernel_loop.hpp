// The block loop shared by the instruction-set variants of the two-joint pose kernel; each
// variant's translation unit instantiates it with its own per-pose arithmetic and stores.
// Everything here has internal linkage (see sincos.hpp for why).
#pragma once

#include <cstddef>
#include <type_traits>

#include "kinematics/sincos.hpp"
#include "kinematics/two_joint_kernel.hpp"

namespace rtsceres::detail {
namespace {

/// Poses per block: the angles, their sines and cosines and the 8 KB of scratch poses stay in L1.
constexpr std::size_t kPosesPerBlock = 64;

/// Whether `Isa` writes a whole block itself (Isa::block, see run_two_joint_poses).
template <typename Isa, typename = void>
struct HasBlock : std::false_type {};
template <typename Isa>
struct HasBlock<Isa, std::void_t<decltype(&Isa::block)>> : std::true_type {};

/// Whether `Isa` computes the sines and cosines of a block itself (Isa::sincos_fast, with the
/// contract of sincos_block_fast), else the loop uses sincos_block_fast.
template <typename Isa, typename = void>
struct HasSinCos : std::false_type {};
template <typename Isa>
struct HasSinCos<Isa, std::void_t<decltype(&Isa::sincos_fast)>> : std::true_type {};

template <typename Isa>
bool block_sincos_fast(const double* x, std::size_t n, double* s, double* c) {
  if constexpr (HasSinCos<Isa>::value)
    return Isa::sincos_fast(x, n, s, c);
  else
    return sincos_block_fast(x, n, s, c);
}

/// `Isa` provides Weights (constructed from TwoJointWeights), pose(w, c1, s1, c2, s2, out16),
/// kCanStream, stream(dst, src, count) (non-temporal copy) and fence(); optionally
/// block(w, c1, s1, c2, s2, count, out, streaming), which writes `count` poses to `out` and returns
/// true, or returns false (nothing written) where it cannot stream to `out` itself.
template <typename Isa>
std::size_t run_two_joint_poses(const TwoJointWeights& weights, const TwoJointBatch& batch) {
  alignas(64) double q1[kPosesPerBlock], q2[kPosesPerBlock];
  alignas(64) double s1[kPosesPerBlock], c1[kPosesPerBlock], s2[kPosesPerBlock], c2[kPosesPerBlock];
  alignas(64) double scratch[16 * kPosesPerBlock];
  const typename Isa::Weights w(weights);
  const bool streaming = Isa::kCanStream && batch.streaming;
  bool streamed = false;
  for (std::size_t start = 0; start < batch.n; start += kPosesPerBlock) {
    const std::size_t count = batch.n - start < kPosesPerBlock ? batch.n - start : kPosesPerBlock;
    // Contiguous angles are read in place; strided ones (interleaved controls) gathered.
    const double* a1 = batch.q1 + start * batch.stride;
    const double* a2 = batch.q2 + start * batch.stride;
    if (batch.stride != 1) {
      for (std::size_t i = 0; i < count; ++i) {
        q1[i] = a1[i * batch.stride];
        q2[i] = a2[i * batch.stride];
      }
      a1 = q1;
      a2 = q2;
    }
    // The fast sine and cosine check their range on the way (NaN and +-Inf fail it), so finite
    // angles in range cost no second pass; otherwise find a non-finite one, or take libm's.
    const bool in_range = block_sincos_fast<Isa>(a1, count, s1, c1) & block_sincos_fast<Isa>(a2, count, s2, c2);
    if (!in_range) {
      for (std::size_t i = 0; i < count; ++i)  // x - x is 0 for finite x, NaN for NaN and +-Inf
        if ((a1[i] - a1[i]) != 0.0 || (a2[i] - a2[i]) != 0.0) {
          if (streamed) Isa::fence();
          return start + i;
        }
      // The fast values stand where they are valid: a pose's bits depend on its angles alone,
      // not on its neighbours in the block.
      sincos_fix_out_of_range(a1, count, s1, c1);
      sincos_fix_out_of_range(a2, count, s2, c2);
    }
    double* out = batch.out + 16 * start;
    if constexpr (HasBlock<Isa>::value) {
      if (Isa::block(w, c1, s1, c2, s2, count, out, streaming)) {
        streamed = streamed || streaming;
        continue;
      }
    }
    double* dst = streaming ? scratch : out;
    for (std::size_t i = 0; i < count; ++i) Isa::pose(w, c1[i], s1[i], c2[i], s2[i], dst + 16 * i);
    if (streaming) {
      Isa::stream(out, scratch, 16 * count);
      streamed = true;
    }
  }
  if (streamed) Isa::fence();
  return batch.n;
}

}  // namespace
}  // namespace rtsceres::detail
