// The residual blocks of the refinement (paper Sec. 4.3, eq. 99): all tool points observed at
// one control position, as a ceres::CostFunction with analytic or automatic derivatives.
//
// Private to the library (the public optimize.hpp stays free of Ceres); the GradientChecker
// tests include it directly.
#pragma once

#include <memory>
#include <vector>

#include <Eigen/Core>
#include <ceres/cost_function.h>

#include "rtsceres/kinematics/so3.hpp"
#include "rtsceres/refinement/optimize.hpp"  // Rotations, Derivatives

namespace rtsceres {

/// (tx, ty, tz) in metres.
constexpr int kTranslationBlockSize = 3;
/// A DH link Tz(d) Rz(gamma) Tx(a) Rx(alpha) (eq. 8) is two screws: (d, gamma_offset) along and
/// about z, (a, alpha) along and about the common normal x; one parameter block each (metres,
/// radians), so a gauge that holds one screw needs no subset manifold.
constexpr int kScrewBlockSize = 2;

/// The chart of a kManifold rotation: R = origin Exp(basis.leftCols(dim) omega).
struct RotationChart {
  Eigen::Matrix3d origin = Eigen::Matrix3d::Identity();
  Eigen::Matrix3d basis = Eigen::Matrix3d::Identity();
  /// 3, or 2 to hold the rotation about basis.col(2).
  int dim = 3;
  /// The rotation at chart coordinates omega (dim values).
  Eigen::Matrix3d rotation(const double* omega) const;
};

/// Size of a rotation parameter block: chart.dim for kManifold, 3 (alpha, beta, gamma) for kEuler.
int rotation_block_size(Rotations rotations, const RotationChart& chart);

/// One tool-frame point observed at the control position of the block.
struct PointObservation {
  /// Index of the tool among the tools of this block (0 .. num_tools - 1).
  int tool = 0;
  /// The point in tool coordinates (EDM: (0, 0, d); camera: d K^-1 [u v 1] / |K^-1 [u v 1]|).
  Eigen::Vector3d local = Eigen::Vector3d::Zero();
  /// The measured point in the reference frame.
  Eigen::Vector3d measured = Eigen::Vector3d::Zero();
  /// sqrt of the weight of the point; the residual is sqrt_weight * (model point - measured).
  double sqrt_weight = 1.0;
  /// kToolPoint: `local` as given. kEdmReading: (0, 0, true distance of the reading `distance`)
  /// from the block's EDM terms. kPixel: the point at ray length `distance` on the ray of the
  /// normalised distorted coordinates `normalized` (K^-1 [u v 1]) from the tool's lens terms.
  PointSource source = PointSource::kToolPoint;
  double distance = 0.0;
  Eigen::Vector2d normalized = Eigen::Vector2d::Zero();
};

/// The sensor parameter blocks of a position block (sensor_terms.hpp), after the tools, in order:
///   for each joint k, one (cos, sin) block per harmonic in encoder_harmonics[k];
///   if edm: (scale_ppm), then (cyclic_cos, cyclic_sin) if cyclic_wavelength > 0;
///   for each tool t with distortion[t]: (k1, k2, k3), (p1, p2).
/// With encoder_harmonics empty the controls are the true angles; otherwise they are readings.
struct SensorLayout {
  std::vector<std::vector<int>> encoder_harmonics;
  bool edm = false;
  double cyclic_wavelength = 0.0;
  std::vector<char> distortion;  // per tool of the block (empty: none)
  bool empty() const;
};

/// Everything constant in the residual block of one control position.
struct PositionBlock {
  Rotations rotations = Rotations::kManifold;
  /// Control values q_1 .. q_J (radians); J = number of joints.
  std::vector<double> controls;
  /// kManifold only: the chart of the base rotation and of each tool rotation (size num_tools).
  RotationChart base_chart;
  std::vector<RotationChart> tool_charts;
  /// Number of tools referenced by `points` (their parameter blocks follow the joints).
  int num_tools = 0;
  /// The caller's index of each of those tools (bookkeeping only; the cost does not read it).
  std::vector<int> global_tool;
  std::vector<PointObservation> points;
  SensorLayout sensors;
};

/// The residual block of one control position (one or more points of one or more tools):
///
///   residuals[3 j .. 3 j + 2] = sqrt_weight_j (M_B M_12(q_1) ... M_J(q_J) M_T(tool_j) [local_j; 1]
///                                              - measured_j),
///
/// the chain of eq. 10 applied right to left as matrix-vector products. Parameter blocks, in order:
///   [0] base rotation (rotation_block_size), [1] base translation (3),
///   [2 + 2k] joint k+1 (d, gamma_offset), [3 + 2k] joint k+1 (a, alpha), k = 0 .. J-1,
///   then for each tool t = 0 .. num_tools-1: rotation (rotation_block_size), translation (3),
///   then the sensor blocks of `sensors` (SensorLayout).
/// Every point depends on each parameter through one translation along, or one rotation about, a
/// known axis, so the analytic Jacobian column of a parameter is n or n x (p - c): a few flops per
/// parameter and point on top of one pass over the chain per position.
/// Parameter block index of each sensor block of a PositionCost (-1: absent).
struct SensorBlockIndex {
  std::vector<std::vector<int>> harmonic;  // per joint (or none), per harmonic
  int edm_scale = -1, edm_cyclic = -1;
  std::vector<int> radial, tangential;  // per tool
};

class GramSums;

class PositionCost final : public ceres::CostFunction {
 public:
  explicit PositionCost(PositionBlock block);
  const SensorBlockIndex& sensor_blocks() const { return index_; }
  bool Evaluate(double const* const* parameters, double* residuals, double** jacobians) const override;
  const PositionBlock& block() const { return block_; }
  /// Whether point j's rows of parameter block b can be non-zero: a point sees the base, the
  /// joints and the encoder terms, its own tool's blocks and, for an EDM reading, the EDM's or,
  /// for a pixel, its tool's lens blocks; Evaluate writes zeros into the others.
  bool point_sees(int j, int b) const;
  /// Adds the lower triangle of [J r]^T [J r] of this block's rows at `parameters` to G
  /// (row-major, width x width, r's column last) without forming J: every column of a point's
  /// rows but the EDM's and the lens's is s (a x u + w) or s w, u the point from its tool's origin,
  /// with a and w shared by the tool's points at the position, so its products are those of a and
  /// w with the moments of (u, 1) over those points (a few per point instead of one per pair of
  /// columns and row). column[k][i]: the Gram column of component i of parameter block k (-1: none),
  /// column[k] nullptr: none of block k's. False if a reading cannot be inverted.
  bool AddGram(double const* const* parameters, const int* const* column, int width, double* G) const;
  /// The same into `sums` (GramSums), which positions with the same columns share.
  bool AddGram(double const* const* parameters, const int* const* column, GramSums& sums) const;

 private:
  const PositionBlock block_;
  SensorBlockIndex index_;
};

/// Where PositionCost::AddGram adds its products: a lower triangle G (row-major, width x width,
/// r's column last), by way of dense sums per list of Gram columns (a tool's at a position), which
/// the positions of a grid share, so that a position's products add to consecutive sums instead
/// of scattering into G. flush() adds the sums to G.
class GramSums {
 public:
  GramSums(int width, double* G);
  GramSums(const GramSums&) = delete;
  GramSums& operator=(const GramSums&) = delete;
  ~GramSums();  // flushes
  int width() const { return width_; }
  /// The sums of the columns `g` (-1: none), row-major g.size() x g.size(), lower triangle in the
  /// order of `g` (entry (i, j), j <= i, is G's (g_i, g_j) or (g_j, g_i)); zero when made.
  double* sums(const std::vector<int>& g);
  /// Adds every sum to G and clears them.
  void flush();
  /// AddGram's buffers, kept from call to call (one GramSums serves one thread).
  struct Scratch;
  Scratch& scratch() { return *scratch_; }

 private:
  struct Columns {
    std::vector<int> g;
    std::vector<double> sums;
  };
  const int width_;
  double* const G_;
  std::vector<Columns> columns_;
  std::size_t last_ = 0;
  std::unique_ptr<Scratch> scratch_;
};

/// The cost function of a block with the requested derivatives: PositionCost (analytic) or a
/// ceres::DynamicAutoDiffCostFunction over the same residuals (automatic).
std::unique_ptr<ceres::CostFunction> make_position_cost(PositionBlock block, Derivatives derivatives);

/// `cost` with its residuals and Jacobians premultiplied by `sqrt_information` (m x m, m the
/// number of residuals of `cost`): r' = S r, J' = S J. With S = L^-1 for a measurement covariance
/// Sigma = L L^T of the residuals, 1/2 |r'|^2 = 1/2 r^T Sigma^-1 r: generalised least squares.
/// Throws std::invalid_argument if S is not m x m or not finite.
std::unique_ptr<ceres::CostFunction> whiten(std::unique_ptr<ceres::CostFunction> cost, Eigen::MatrixXd sqrt_information);

}  // namespace rtsceres
