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

#include "rtsceres/kinematics/kinematic_model.hpp"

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

/// What an observation's tool-frame point is made of, and so which sensor terms it sees.
///  - kToolPoint: the point `local` as given (no EDM or lens term).
///  - kEdmReading: the EDM point (0, 0, d) of the distance reading `distance`, d = the true
///    distance of that reading under the model's EdmError.
///  - kPixel: the point at ray length `distance` on the view ray of pixel `pixel` (u, v) of the
///    tool's camera (eq. 96): d [x, y, 1] / |[x, y, 1]|, (x, y) = undistort(K^-1 [u, v, 1]), with
///    the K of the model's camera (fixed, paper footnote 10) and its lens distortion.
enum class PointSource { kToolPoint, kEdmReading, kPixel };

/// One measured point: at control readings q (length dof, radians) a point of tool `tool` was
/// measured at `measured` (reference frame, metres). The caller decides which points enter the
/// cost (the paper's methods A/B). The controls are encoder readings: the model's EncoderError
/// turns them into true angles (none: they are the angles).
struct Observation {
  std::vector<double> controls;
  std::string tool;
  /// The tool-frame point (metres) for kToolPoint; ignored otherwise.
  Eigen::Vector3d local = Eigen::Vector3d::Zero();
  Eigen::Vector3d measured = Eigen::Vector3d::Zero();
  /// Weight of the point (>= 0); its residual is sqrt(weight * tool_weight) (model - measured).
  double weight = 1.0;
  PointSource source = PointSource::kToolPoint;
  /// kEdmReading: the distance reading (m); kPixel: the ray length from the camera centre (m).
  double distance = 0.0;
  /// kPixel: the pixel (u, v).
  Eigen::Vector2d pixel = Eigen::Vector2d::Zero();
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

/// Which sensor terms optimize() estimates besides the geometry. Candidates: the lens distortion
/// of a camera seen through kPixel points that reach at least half-way to the image corners (an
/// image grid; the paper's three pixels one pixel apart do not), the encoder harmonics of every
/// joint (OptimizeOptions::encoder_harmonics), EDM scale and, with a known unit length, cyclic
/// error, seen through kEdmReading points.
///  - kIdentified (default): every candidate term the observations identify (see
///    kIdentificationTolerance); the others are held at their start values and named in
///    OptimizeResult::held and ::identification.
///  - kAll: every candidate term, and every camera seen through pixels; one the observations do
///    not determine leaves the Jacobian rank deficient (and no standard deviations).
///  - kNone: none, the rigid model of the paper; the start model's sensor errors apply as they are.
enum class SensorTerms { kIdentified, kAll, kNone };

/// A candidate sensor parameter counts as identified when its Jacobian column, normalised, keeps
/// at least this norm after projection onto the span of the geometry's and the previously
/// accepted columns (the sine of its angle to that span), and what it keeps is well above what
/// the rank test calls zero (kRankTolerance of the largest singular value; the paper's one-pixel
/// offsets move a point by ~1e-9 m per unit of k1). Below it the parameter's standard deviation
/// would exceed that of an orthogonal one by 1e6 or more: nothing a measurement fixes. Exact
/// linear dependences (k2 and k3 against k1 on pixels of one radius) sit at ~1e-16.
constexpr double kIdentificationTolerance = 1e-6;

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

  /// Sensor terms to estimate (see SensorTerms); each block can also be held by name with
  /// `constant`: "distortion" (every camera), "camera.cam" (one camera: k1, k2, k3, p1, p2),
  /// "camera.cam.radial", "camera.cam.k1", "encoders", "encoder.joint1", "encoder.joint1.h2",
  /// "encoder.joint1.h2.cos", "edm", "edm.scale", "edm.cyclic".
  SensorTerms sensors = SensorTerms::kIdentified;
  /// Encoder harmonics 1 .. encoder_harmonics are candidates on every joint, besides those the
  /// start model already has (0: only those).
  int encoder_harmonics = 2;
  /// Unit length (m) of the EDM's cyclic error: its cyclic_cos, cyclic_sin are candidates when it
  /// is known: > 0 here, or the start model's cyclic_wavelength (0: that one, or no cyclic term).
  double edm_cyclic_wavelength = 0.0;
  /// Bounds of the sensor terms: each encoder coefficient (rad; real errors are arc seconds),
  /// the EDM scale (ppm), each cyclic coefficient (m), each distortion coefficient.
  double encoder_bound = 1e-3;
  double edm_scale_bound = 1000.0;
  double edm_cyclic_bound = 1e-2;
  double distortion_bound = 10.0;
};

/// Whether a candidate sensor parameter was estimated, and why (kIdentificationTolerance).
struct ParameterIdentification {
  std::string name;        ///< as in OptimizeResult::parameter_names, e.g. "camera.cam.k1"
  bool estimated = false;  ///< free in the fit
  /// Sine of the angle between its Jacobian column and the span of the geometry's and the
  /// earlier accepted columns, at the start (0 .. 1; below kIdentificationTolerance: not identified).
  double independence = 0.0;
  std::string reason;      ///< "identified", "not identified by the observations", "constant", "sensors='all'"
};

struct OptimizeResult {
  /// The optimised model (tools without observations and camera intrinsics unchanged).
  KinematicModel model;
  double initial_cost = 0.0;  ///< 1/2 sum of squared (robustified) residuals at the start
  double final_cost = 0.0;    ///< ... at the solution
  int iterations = 0;         ///< minimizer iterations after the start (= callback calls - 1)
  /// CONVERGENCE (Ceres's tests, or the cost reached the round-off of the measured points),
  /// NO_CONVERGENCE, USER_SUCCESS (the callback stopped it), FAILURE, ...
  std::string termination;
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
  /// Then the sensor parameters (unless sensors kNone): per joint and harmonic h the encoder
  /// coefficients "encoder.joint1.h1.cos", ".sin" (rad, sensor_corrections.hpp), "edm.scale_ppm"
  /// (ppm), "edm.cyclic_cos", "edm.cyclic_sin" (m), per camera "camera.cam.k1", k2, k3, p1, p2.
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
  /// One entry per candidate sensor parameter (empty with sensors kNone), parameter order.
  std::vector<ParameterIdentification> identification;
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
/// The same, with observations the caller no longer needs: their readings are resolved in place
/// instead of in a copy (one allocation and release less per point).
OptimizeResult optimize(const KinematicModel& start, std::vector<Observation>&& observations,
                        const OptimizeOptions& options = {});

/// The refinement's residuals and their Jacobian by the free parameters, as optimize() sets the
/// problem up for `start`, `observations` and `options` (the same weighting, gauge, held
/// parameters, sensor terms and their identification at the start, whitening): each control
/// position's PositionCost (optimize_cost.hpp) evaluated by its CostFunction::Evaluate with
/// Jacobians (analytic, or Ceres's automatic derivatives with Derivatives::kAutomatic).
struct ResidualJacobian {
  /// Rows 3 i .. 3 i + 2 belong to observation i: sqrt(w_i) (model point - measured point),
  /// whitened within its position with position_covariances; zero rows for weight 0. The robust
  /// loss is not applied (optimize() applies it to these residuals).
  Eigen::VectorXd residuals;
  /// d residuals / d parameters, 3 n x k (n observations, k free parameters).
  Eigen::MatrixXd jacobian;
  /// The free parameters where they were evaluated, in the solver's coordinates: Euler angles
  /// (kEuler) or chart coordinates about the start's rotation (kManifold, 0 at the start),
  /// metres, radians and the sensor terms' units, in parameter-block order.
  Eigen::VectorXd parameters;
  /// One name per column, e.g. "base.alpha" (kEuler) or "base.w1" (a manifold chart), "joint1.d",
  /// "camera.cam.k1".
  std::vector<std::string> parameter_names;
  /// What the gauge, `constant` and the identification hold (as OptimizeResult::held).
  std::vector<std::string> held;
};

/// The residuals and Jacobian of the refinement of `start` (see ResidualJacobian), at the start
/// or, with `parameters` (k values, ResidualJacobian::parameters' order), there. Throws
/// std::invalid_argument for what optimize() refuses, for `parameters` of the wrong length or
/// not finite, and if a reading cannot be inverted at `parameters`.
ResidualJacobian residual_jacobian(const KinematicModel& start, const std::vector<Observation>& observations,
                                   const OptimizeOptions& options = {}, const Eigen::VectorXd* parameters = nullptr);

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
SensorTerms sensors_from_string(const std::string& name);  ///< "identified", "all", "none"
CovarianceAlgorithm covariance_from_string(const std::string& name);  ///< "qr", "ceres"
/// The names those parsers accept.
std::string to_string(Rotations rotations);
std::string to_string(Gauge gauge);
std::string to_string(Loss loss);
std::string to_string(Derivatives derivatives);
std::string to_string(SensorTerms sensors);
std::string to_string(CovarianceAlgorithm covariance);

}  // namespace rtsceres
