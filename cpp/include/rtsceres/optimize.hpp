// Refinement of a kinematic model by bounded nonlinear least squares (paper Sec. 4.3, eq. 98-99):
// one Ceres problem over the base, DH and tool parameters, residuals = model point - measured
// point for every observed tool point.
#pragma once

#include <cstddef>
#include <functional>
#include <map>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "rtsceres/kinematic_model.hpp"

namespace rtsceres {

/// How a rotation (base, tools) is parametrised.
///  - kManifold: a chart of SO(3) centred at a fixed R_0, R = R_0 Exp(B omega), omega a 3-vector
///    (radians) in the body frame, B an orthonormal basis (identity), or a 2-vector spanning the
///    first two columns of B when the rotation about the third is held (the EDM roll, see
///    below). Well conditioned everywhere; no bounds apply.
///  - kEuler: the paper's ZYX Euler angles (alpha, beta, gamma), R = Rz(gamma) Ry(beta) Rx(alpha)
///    (eq. 83); singular at the gimbal lock beta = +-pi/2.
enum class Rotations { kManifold, kEuler };

/// Analytic Jacobians (default) or Ceres automatic differentiation of the same residuals.
enum class Derivatives { kAnalytic, kAutomatic };

/// One measured point: at controls q (length dof, radians) the point `local` of tool `tool`
/// (tool coordinates, metres) was measured at `measured` (reference frame, metres). The caller
/// decides which points enter the cost (the paper's methods A/B): an EDM point is (0, 0, d), a
/// camera point d K^-1 [u v 1] / |K^-1 [u v 1]| with the fixed intrinsics (paper footnote 10).
struct Observation {
  std::vector<double> controls;
  std::string tool;
  Eigen::Vector3d local = Eigen::Vector3d::Zero();
  Eigen::Vector3d measured = Eigen::Vector3d::Zero();
  /// Weight of the point (>= 0); its residual is sqrt(weight * tool_weight) (model - measured).
  double weight = 1.0;
};

/// Which parameters the solver sees.
///  - kFixed (default): the minimal, identifiable problem. d_1 and gamma_offset_1 are held (the
///    base rotation about / translation along z_1 duplicates them), all of the last joint is held
///    (Tz(d) Rz(o) commutes with Rz(q) and Tx(a) Rx(alpha) is absorbed by the tools), and a tool
///    whose observed points are collinear (the EDM: points on its ray) keeps its rotation about
///    that line, a tool seen at one point only its rotation. 6 + 4 (J - 2) + 2 + 6 T parameters
///    when every tool sees three non-collinear points (20 for the RTS); 19 with the EDM on its
///    ray. Standard deviations are reported.
///  - kFree: all 6 + 4 J + 6 T parameters of eq. 99 (26), as in the paper; no standard deviations.
enum class Gauge { kFixed, kFree };

/// Robust loss applied to each point's squared residual (see OptimizeOptions::loss).
enum class Loss { kNone, kHuber, kCauchy };

/// How the covariance of the parameters is computed (gauge kFixed).
///  - kQr (default): from the QR factor of the Jacobian at the solution that also gives the rank,
///    (J^T J)^-1 = V S^-2 V^T with R = U S V^T: one QR of the m x n Jacobian.
///  - kCeres: ceres::Covariance with DENSE_SVD (the same quantity; it also forms the thin U of
///    the m x n Jacobian, ~50 ms on a 2000-position grid, several times the whole solve).
enum class CovarianceAlgorithm { kQr, kCeres };

/// Singular values below this fraction of the largest count as zero in `OptimizeResult::rank`
/// (and make the covariance unavailable). Genuine directions of the RTS problem sit at
/// >= 1e-6 relative even next to the gimbal lock; exact symmetries at ~1e-16.
constexpr double kRankTolerance = 1e-10;
/// Tool points whose spread perpendicular to their best line is below this fraction of their
/// largest norm count as collinear (the EDM ray); the rotation about that line is then held.
constexpr double kCollinearTolerance = 1e-9;

struct OptimizeOptions {
  Rotations rotations = Rotations::kManifold;
  Gauge gauge = Gauge::kFixed;
  Derivatives derivatives = Derivatives::kAnalytic;
  /// Robust loss on each point's |residual|^2. With a loss every point gets its own residual
  /// block, so one gross point does not discount the other points of its position; without,
  /// one block holds all points of a control position.
  Loss loss = Loss::kNone;
  /// Scale of the robust loss in metres (weighted residual): errors below it count quadratically.
  double loss_scale = 1e-3;
  /// Weight per tool name, multiplying each point's own weight; missing tools weigh 1.
  std::map<std::string, double> tool_weights;
  /// Bounds of the paper (Sec. 4.3): |t| <= translation_bound for the base and tool translations
  /// and the DH d and a (metres); |angle| <= rotation_bound for the DH gamma_offset and alpha
  /// and, with kEuler, the Euler angles. A bound acts in the parametrisation it is written in:
  /// manifold rotations are unbounded. Only free parameters are bounded.
  double translation_bound = 1e-2;
  double rotation_bound = 3.14159265358979323846;
  int max_iterations = 100;
  /// Ceres's convergence tests (Solver::Options). The defaults are tight enough to reach
  /// round-off on noise-free data, where the cost goes to ~1e-25.
  double function_tolerance = 1e-12;
  double gradient_tolerance = 1e-14;
  double parameter_tolerance = 1e-12;
  /// Parameters or groups held at their start values: "base", "base.rotation",
  /// "base.translation", "base.tx", "joint2", "joint1.a", "tool.cam", "tool.cam.rotation",
  /// "tool.cam.translation", "tool.edm.tz", and Euler names like "base.alpha" with kEuler.
  std::vector<std::string> constant;
  /// Print Ceres's per-iteration log and a summary to stdout.
  bool verbose = false;
  /// Called after every iteration (0 = the start) with the cost; return false to stop early
  /// (termination USER_SUCCESS). An exception thrown here aborts the solve and is rethrown.
  std::function<bool(int iteration, double cost)> callback;
  /// Compute standard deviations (gauge kFixed only), and how.
  bool compute_covariance = true;
  CovarianceAlgorithm covariance = CovarianceAlgorithm::kQr;
  /// Threads for Ceres's residual and Jacobian evaluation.
  int num_threads = 1;
  /// Generalised least squares: the covariance Sigma_p (m^2) of the measured points of each
  /// control position p, one matrix per position in the order in which the positions first
  /// appear among the observations of positive weight, 3k x 3k for its k such points in
  /// observation order. The position's residuals (model - measured, times sqrt(weight)) are
  /// whitened by L^-1, Sigma_p = L L^T, so correlated and anisotropic errors (a pointing error
  /// shared by a position's points, EDM noise along the ray, pixel noise across it) weigh as
  /// they should, and the standard deviations are the a-priori ones, (J^T Sigma^-1 J)^-1, not
  /// rescaled by the residual variance. Each Sigma_p must be symmetric positive definite. Needs
  /// loss kNone (a robust loss acts on single points). Empty (default): ordinary least squares.
  std::vector<Eigen::MatrixXd> position_covariances;
};

struct OptimizeResult {
  /// The optimised model (tools without observations and camera intrinsics unchanged).
  KinematicModel model;
  double initial_cost = 0.0;  ///< 1/2 sum of squared (robustified) residuals at the start
  double final_cost = 0.0;    ///< ... at the solution
  int iterations = 0;         ///< minimizer iterations after the start (= callback calls - 1)
  std::string termination;    ///< CONVERGENCE, NO_CONVERGENCE, USER_SUCCESS, FAILURE, ...
  std::string message;        ///< Ceres's explanation of the termination
  double time_s = 0.0;        ///< wall time of optimize(), set-up and diagnostics included
  double solve_time_s = 0.0;  ///< wall time of ceres::Solve alone

  /// Numerical rank of the weighted Jacobian at the solution (rows of a point scaled by
  /// sqrt(rho') of the robust loss), with respect to the free parameters in the solver's
  /// coordinates (radians, metres), rank tolerance kRankTolerance; its singular values in
  /// decreasing order; condition = largest / smallest (infinite if the smallest is 0).
  int rank = 0;
  double condition = 0.0;
  std::vector<double> singular_values;

  /// All 6 + 4 J + 6 T parameters of eq. 99 in table form (paper Tables 6-7): base
  /// (alpha, beta, gamma, tx, ty, tz), joint k (d, gamma_offset, a, alpha), then each observed
  /// tool in name order (alpha, beta, gamma, tx, ty, tz), rotations as ZYX Euler angles
  /// R = Rz(gamma) Ry(beta) Rx(alpha). Names like "base.alpha", "joint1.d", "tool.cam.tx".
  /// With kEuler the Euler angles are the optimised ones; with kManifold those of
  /// rotation_to_euler_zyx of the optimised rotation.
  std::vector<std::string> parameter_names;
  Eigen::VectorXd parameters;
  /// Standard deviations of `parameters` (same order): sqrt of the diagonal of the covariance
  /// (J^T J)^-1 (see CovarianceAlgorithm) times the residual variance 2 final_cost /
  /// (num_residuals - num_parameters), propagated to the Euler angles for kManifold; 0 for held
  /// parameters. With a robust loss this is the usual reweighted approximation. With
  /// position_covariances J is the whitened Jacobian and the factor is 1 (the noise is known).
  /// Empty for kFree, or if the Jacobian is rank deficient or num_residuals <= num_parameters.
  /// Near the gimbal lock the Euler alpha and gamma of a rotation are ill-determined, and their
  /// deviations large, whatever the parametrisation; exactly at it they are infinite.
  Eigen::VectorXd standard_deviations;
  /// Human-readable list of what was held (gauge and `constant`).
  std::vector<std::string> held;
  /// Remarks, e.g. why no standard deviations were computed.
  std::vector<std::string> notes;

  int num_residuals = 0;   ///< 3 per point
  int num_parameters = 0;  ///< free parameters (tangent dimensions) seen by the solver
  int num_positions = 0;   ///< distinct control positions
  int num_points = 0;      ///< points with weight > 0
  /// 2 final_cost / (num_residuals - num_parameters) (0 without redundancy): the estimated
  /// variance of a residual. With position_covariances that describe the noise it is ~1, less
  /// where some directions have (almost) no noise: their whitened residuals are ~0.
  double variance_factor = 0.0;
};

/// Refine `start` against `observations` (paper Sec. 4.3): minimise
/// 1/2 sum_i w_i rho(|M_{B,T_i}(q_i) [local_i; 1] - measured_i|^2) over the parameters of eq. 99
/// with the paper's bounds, by Levenberg-Marquardt (Ceres). Throws std::invalid_argument for
/// bad input: an unknown tool, wrong control count, non-finite values, negative weights, bad
/// options, or a start model outside the bounds (naming the parameter and the bound).
OptimizeResult optimize(const KinematicModel& start, const std::vector<Observation>& observations,
                        const OptimizeOptions& options = {});

/// The control positions of `observations`: for each distinct control vector, the indices of its
/// observations of positive `weights` (one weight per observation), positions in the order they
/// first appear, indices increasing. optimize() forms one residual block per position from
/// them, and OptimizeOptions::position_covariances follows this order.
std::vector<std::vector<std::size_t>> group_positions(const std::vector<Observation>& observations,
                                                      const std::vector<double>& weights);

/// Parameter names of eq. 99 for `model` and the given tools (see OptimizeResult::parameter_names).
std::vector<std::string> parameter_names(const KinematicModel& model, const std::vector<std::string>& tools);

/// Option parsers for bindings and command lines; std::invalid_argument lists the choices.
Rotations rotations_from_string(const std::string& name);   ///< "manifold", "euler"
Gauge gauge_from_string(const std::string& name);           ///< "fixed", "free"
Loss loss_from_string(const std::string& name);             ///< "none", "huber", "cauchy"
Derivatives derivatives_from_string(const std::string& name);  ///< "analytic", "automatic"
CovarianceAlgorithm covariance_from_string(const std::string& name);  ///< "qr", "ceres"
/// The names those parsers accept.
std::string to_string(Rotations rotations);
std::string to_string(Gauge gauge);
std::string to_string(Loss loss);
std::string to_string(Derivatives derivatives);
std::string to_string(CovarianceAlgorithm covariance);

}  // namespace rtsceres
