// The batched pose kernel of two-joint chains (every RTS): types shared by its instruction-set
// variants (two_joint_kernel_{generic,avx2,avx512}.cpp) and the run-time dispatch
// (pose_kernel.cpp). Internal to the library.
#pragma once

#include <cstddef>

namespace rtsceres::detail {

/// The pose of a two-joint chain as a bilinear form in u = (cos q_1, sin q_1, 1) and
/// v = (cos q_2, sin q_2, 1): M(q) = C_0 Rz(q_1) C_1 Rz(q_2) C_2 = sum_ab u_a v_b W_ab, with
/// W_ab = C_0 Z_a C_1 Z_b C_2 (see kinematic_model.cpp). w[3a + b] holds the top three rows of
/// W_ab, row-major, then four unused doubles: one pose row per 4 doubles, 64-byte aligned, so
/// the vector kernels load whole rows.
struct alignas(64) TwoJointWeights {
  double w[9][16];
  /// The same pose factored as M = A(q_1) B(q_2), A = sum_a u_a L_a (top three rows of
  /// C_0 Rz(q_1) C_1, L_a = C_0 Z_a C_1) and B = Rz(q_2) C_2, for the variants that take fewer
  /// multiply-adds that way: row r of M is alpha_r C2_0 + beta_r C2_1 + sum_a u_a K_ar, with
  /// (A_r0, A_r1) = sum_a u_a (L_a[r, 0], L_a[r, 1]), alpha_r = A_r0 c_2 + A_r1 s_2,
  /// beta_r = A_r1 c_2 - A_r0 s_2 and K_ar = L_a[r, 2] C2_2 + L_a[r, 3] C2_3 (C2_k: row k of C_2).
  double k[9][4];       // K_ar at [3 a + r]
  double c2[2][4];      // C2_0, C2_1
  double l01[3][3][2];  // L_a[r, 0], L_a[r, 1] at [a][r]
};

/// One kernel call: pose i has the controls (q1[i * stride], q2[i * stride]) and is written
/// row-major to out[16 i .. 16 i + 16).
struct TwoJointBatch {
  const double* q1;
  const double* q2;
  std::size_t stride;
  std::size_t n;
  double* out;
  bool streaming;  // non-temporal stores (PoseStores::streaming), where the variant has them
};

/// A kernel variant. Returns n, or the index of the first pose whose controls are not finite;
/// then the poses from that block on are not written.
using TwoJointKernel = std::size_t (*)(const TwoJointWeights&, const TwoJointBatch&);

std::size_t two_joint_poses_generic(const TwoJointWeights& weights, const TwoJointBatch& batch);
#if defined(RTSCERES_X86_KERNELS)
std::size_t two_joint_poses_avx2(const TwoJointWeights& weights, const TwoJointBatch& batch);
std::size_t two_joint_poses_avx512(const TwoJointWeights& weights, const TwoJointBatch& batch);
#endif

/// The variant selected by set_pose_kernel (the best the CPU runs, by default).
TwoJointKernel selected_two_joint_kernel();

}  // namespace rtsceres::detail
