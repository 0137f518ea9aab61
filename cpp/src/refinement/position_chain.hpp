// What the rows of every point of a refinement position share (the encoder-corrected controls,
// the base and joint frames, each tool's frame) and the tool-frame point of a reading: used by
// PositionCost::Evaluate (optimize_cost.cpp) and by its normal equations from moments
// (position_gram.cpp). Private to the library.
#pragma once

#include <array>
#include <cstddef>

#include <Eigen/Core>

#include "refinement/optimize_cost.hpp"

namespace rtsceres::detail {

// Joints a PositionCost handles on the stack; an RTS has 2.
constexpr int kMaxJoints = 16;
// Encoder harmonics per joint a PositionCost handles on the stack.
constexpr std::size_t kMaxHarmonics = 64;

using Mat3 = Eigen::Matrix3d;
using Vec3 = Eigen::Vector3d;

/// Rotation and parent-frame generator of a rotation parameter block: an increment d of the
/// block rotates the frame by the parent-frame rotation vector G d, i.e. dR = hat(G d) R.
void rotation_and_generator(Rotations mode, const RotationChart& chart, const double* p, Mat3* R, Mat3* G);

/// What the Jacobian rows of every point of a position share: the true control angles, the base
/// and the joint frames of the chain.
struct PositionChain {
  // True control angles: the readings inverted by the encoder terms, with 1 + e_k'(psi_k).
  std::array<double, kMaxJoints> psi{}, psi_denominator{};
  // d psi_k / d(cos, sin) of harmonic h is -(cos h psi_k, sin h psi_k) / (1 + e_k'(psi_k)), the
  // same for every point of the position: once per joint and harmonic.
  // Fixed storage (no allocation per position): true_controls refuses more than kMaxHarmonics.
  std::array<std::array<std::array<double, 2>, kMaxHarmonics>, kMaxJoints> harmonic_partial;
  static_assert(sizeof(std::array<double, 2>) == 2 * sizeof(double), "a joint's partials are consecutive pairs");
  Mat3 R_base, G_base;
  Vec3 t_base;
  // Per joint the axis z_k and origin of Tz/Rz and the axis x_k and origin of Tx/Rx (the common
  // normal after the joint rotation).
  Eigen::Matrix<double, 3, Eigen::Dynamic, Eigen::ColMajor, 3, kMaxJoints> z_axis, z_origin, x_axis, x_origin;
  Mat3 R_flange;
  Vec3 t_flange;
};

/// PositionChain::psi, ::psi_denominator and ::harmonic_partial; false if an encoder inversion
/// fails.
bool true_controls(const PositionBlock& block, const SensorBlockIndex& index, double const* const* parameters,
                   PositionChain* c);

/// Forward pass over the joints, world frame: M_{k} = M_{k-1} Tz(d) Rz(psi + o) Tx(a) Rx(alpha),
/// from the base (PositionChain::R_base, ::t_base) to the flange.
void forward_pass(double const* const* parameters, int J, PositionChain* c);

/// A tool's frame at the position: its rotation and translation blocks applied to the flange.
struct ToolFrame {
  int rot_block = 0;  // its rotation block; the translation block follows
  Mat3 R_world;       // tool orientation in the reference frame
  Vec3 t_world;       // tool origin in the reference frame
  Mat3 H_tool;        // reference-frame generator of the tool rotation (with Jacobians)
};

/// Its frame and, with `jacobians`, its rotation generator.
ToolFrame tool_frame(const PositionBlock& block, const PositionChain& c, double const* const* parameters, int J,
                     int tool, bool jacobians);

/// The tool-frame point of a point's readings, and its derivatives by the sensor terms.
struct ReadingPoint {
  Vec3 local;
  double edm_denominator = 1.0;  // kEdmReading: 1 + e'(d)
  double edm_phase[2] = {0.0, 0.0};  // kEdmReading with a cyclic block: cos, sin of 2 pi d / wavelength
  Eigen::Matrix<double, 3, 5> d_local_lens;  // kPixel: by (k1, k2, k3, p1, p2), with Jacobians
};

/// False if a reading cannot be inverted.
bool reading_point(const PositionBlock& block, const SensorBlockIndex& index, double const* const* parameters,
                   const PointObservation& pt, bool jacobians, ReadingPoint* r);

}  // namespace rtsceres::detail
