#include "rtsceres/optimize.hpp"

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <exception>
#include <iostream>
#include <limits>
#include <memory>
#include <mutex>
#include <optional>
#include <sstream>
#include <utility>

#include <Eigen/Dense>
#include <ceres/ceres.h>
#include <glog/logging.h>

#include "optimize_cost.hpp"
#include "rtsceres/errors.hpp"
#include "rtsceres/transforms.hpp"

namespace rtsceres {
namespace {

using Mat3 = Eigen::Matrix3d;
using Vec3 = Eigen::Vector3d;
constexpr double kInf = std::numeric_limits<double>::infinity();

// Levenberg-Marquardt starts nearly as Gauss-Newton: a start from the geometric extraction is
// within millimetres and milliradians, and Ceres's default radius (1e4) damps the small singular
// directions (the camera roll, the gimbal-locked Euler angles) for ~8 iterations while the
// radius grows by at most 3x per step. A failed step shrinks it again.
constexpr double kInitialTrustRegionRadius = 1e10;
// Rows of the Jacobian per re-triangularisation in the QR at the solution: [R; 256 rows] of
// ~20 columns is ~45 KB, cache-resident.
constexpr int kQrChunkRows = 256;
/// A position covariance is accepted as symmetric up to this fraction of its largest entry: a
/// few roundings of the products it is assembled from (J Sigma J^T), far below any asymmetry
/// that would be a mistake.
constexpr double kCovarianceSymmetryTolerance = 1e-12;

/// glog is initialised once, silently: Ceres logs nothing unless `verbose` asks for the
/// per-iteration table (which goes to stdout). A host that initialised glog itself keeps its
/// own settings.
void init_logging() {
  static std::once_flag once;
  std::call_once(once, [] {
    if (google::IsGoogleLoggingInitialized()) return;
    google::InitGoogleLogging("rtsceres");
    FLAGS_logtostderr = false;
    FLAGS_alsologtostderr = false;
    FLAGS_stderrthreshold = google::GLOG_FATAL;
    FLAGS_minloglevel = google::GLOG_FATAL;
  });
}

std::string fmt(double v) {
  std::ostringstream s;
  s.precision(10);
  s << v;
  return s.str();
}

/// Rotation (Euler angles or chart coordinates), translation, and the two screws of a DH link.
enum class Kind { kRotation, kTranslation, kZScrew, kXScrew };

/// One Ceres parameter block with its reporting names, held components and bounds.
struct Block {
  std::string prefix;  // "base", "joint1", "tool.cam"
  std::string name;    // "base.rotation", "joint1.z", "tool.cam.translation"
  Kind kind = Kind::kTranslation;
  int size = 3;  // Ceres block size: 3, 2 for screws and for a chart with a held direction
  std::array<double, 3> values{};
  std::array<bool, 3> held{};
  std::array<double, 3> bound{kInf, kInf, kInf};
  RotationChart chart;  // kManifold rotations
  int num_held() const { return static_cast<int>(std::count(held.begin(), held.begin() + size, true)); }
  bool constant() const { return num_held() == size; }
  void hold() { held = {true, true, true}; }
  /// Entries in the table of eq. 99: rotations always have three (Euler angles).
  int reported_size() const { return kind == Kind::kRotation ? 3 : size; }
};

const char* const kRotationNames[3] = {"alpha", "beta", "gamma"};
const char* const kTranslationNames[3] = {"tx", "ty", "tz"};
const char* const kZScrewNames[2] = {"d", "gamma_offset"};
const char* const kXScrewNames[2] = {"a", "alpha"};

std::string component_name(const Block& b, int i) {
  const char* c = b.kind == Kind::kRotation ? kRotationNames[i]
                  : b.kind == Kind::kZScrew ? kZScrewNames[i]
                  : b.kind == Kind::kXScrew ? kXScrewNames[i]
                                            : kTranslationNames[i];
  return b.prefix + "." + c;
}

bool is_length(const Block& b, int i) {
  return b.kind == Kind::kTranslation || ((b.kind == Kind::kZScrew || b.kind == Kind::kXScrew) && i == 0);
}

/// Parent-frame generator of ZYX Euler angles: d(alpha, beta, gamma) turns the frame by the
/// rotation vector A d (columns Rz Ry e_x, Rz e_y, e_z).
Mat3 euler_generator(const Vec3& e) {
  const double cb = std::cos(e(1)), sb = std::sin(e(1)), cg = std::cos(e(2)), sg = std::sin(e(2));
  Mat3 A;
  A << cg * cb, -sg, 0.0, sg * cb, cg, 0.0, -sb, 0.0, 1.0;
  return A;
}

Mat3 block_rotation(const Block& b, Rotations mode) {
  if (mode == Rotations::kEuler) return euler_zyx_to_rotation(b.values[0], b.values[1], b.values[2]);
  return b.chart.rotation(b.values.data());
}

/// An orthonormal, right-handed basis whose third column is the unit vector `axis`.
Mat3 basis_with_third_axis(const Vec3& axis) {
  const Vec3 z = axis.normalized();
  const Vec3 helper = std::abs(z.x()) < 0.9 ? Vec3::UnitX() : Vec3::UnitY();
  const Vec3 x = helper.cross(z).normalized();
  Mat3 B;
  B.col(0) = x;
  B.col(1) = z.cross(x);
  B.col(2) = z;
  return B;
}

/// How the observed tool-frame points of one tool constrain its rotation.
struct ToolSpread {
  enum { kFull, kCollinear, kSinglePoint } kind = kFull;
  Vec3 axis = Vec3::UnitZ();  // direction of the line (kCollinear)
};

ToolSpread tool_spread(const std::vector<Vec3>& points) {
  Vec3 mean = Vec3::Zero();
  double scale = 0.0;
  for (const Vec3& p : points) {
    mean += p;
    scale = std::max(scale, p.norm());
  }
  mean /= static_cast<double>(points.size());
  Mat3 scatter = Mat3::Zero();
  for (const Vec3& p : points) scatter += (p - mean) * (p - mean).transpose();
  scatter /= static_cast<double>(points.size());
  const Eigen::SelfAdjointEigenSolver<Mat3> eig(scatter);
  const Vec3 spread = eig.eigenvalues().cwiseMax(0.0).cwiseSqrt();  // increasing
  const double tol = kCollinearTolerance * std::max(scale, std::numeric_limits<double>::min());
  ToolSpread s;
  if (spread(2) <= tol) {
    s.kind = ToolSpread::kSinglePoint;
  } else if (spread(1) <= tol) {
    s.kind = ToolSpread::kCollinear;
    s.axis = eig.eigenvectors().col(2);
  }
  return s;
}

void validate_options(const OptimizeOptions& o) {
  auto positive = [](double v, const char* name, const char* unit) {
    if (std::isnan(v) || v <= 0.0)
      throw std::invalid_argument(std::string(name) + " must be > 0 " + unit + " (or inf for no bound), got " + fmt(v));
  };
  positive(o.translation_bound, "translation_bound", "m");
  positive(o.rotation_bound, "rotation_bound", "rad");
  if (!(std::isfinite(o.loss_scale) && o.loss_scale > 0.0))
    throw std::invalid_argument("loss_scale must be a finite residual size > 0 m, got " + fmt(o.loss_scale));
  if (o.num_threads < 1) throw std::invalid_argument("num_threads must be >= 1, got " + std::to_string(o.num_threads));
  if (o.max_iterations < 0)
    throw std::invalid_argument("max_iterations must be >= 0, got " + std::to_string(o.max_iterations));
  auto tolerance = [](double v, const char* name) {
    if (!(std::isfinite(v) && v >= 0.0))
      throw std::invalid_argument(std::string(name) + " must be finite and >= 0, got " + fmt(v));
  };
  tolerance(o.function_tolerance, "function_tolerance");
  tolerance(o.gradient_tolerance, "gradient_tolerance");
  tolerance(o.parameter_tolerance, "parameter_tolerance");
}

class ForwardingCallback final : public ceres::IterationCallback {
 public:
  explicit ForwardingCallback(const std::function<bool(int, double)>& fn) : fn_(fn) {}
  ceres::CallbackReturnType operator()(const ceres::IterationSummary& s) override {
    try {
      return fn_(s.iteration, s.cost) ? ceres::SOLVER_CONTINUE : ceres::SOLVER_TERMINATE_SUCCESSFULLY;
    } catch (...) {
      error_ = std::current_exception();
      return ceres::SOLVER_ABORT;
    }
  }
  std::exception_ptr error() const { return error_; }

 private:
  const std::function<bool(int, double)>& fn_;
  std::exception_ptr error_;
};

}  // namespace

Rotations rotations_from_string(const std::string& name) {
  if (name == "manifold") return Rotations::kManifold;
  if (name == "euler") return Rotations::kEuler;
  throw std::invalid_argument("rotations must be 'manifold' or 'euler', got '" + name + "'");
}

Gauge gauge_from_string(const std::string& name) {
  if (name == "fixed") return Gauge::kFixed;
  if (name == "free") return Gauge::kFree;
  throw std::invalid_argument("gauge must be 'fixed' or 'free', got '" + name + "'");
}

Loss loss_from_string(const std::string& name) {
  if (name == "none") return Loss::kNone;
  if (name == "huber") return Loss::kHuber;
  if (name == "cauchy") return Loss::kCauchy;
  throw std::invalid_argument("loss must be 'none', 'huber' or 'cauchy', got '" + name + "'");
}

Derivatives derivatives_from_string(const std::string& name) {
  if (name == "analytic") return Derivatives::kAnalytic;
  if (name == "automatic") return Derivatives::kAutomatic;
  throw std::invalid_argument("derivatives must be 'analytic' or 'automatic', got '" + name + "'");
}

CovarianceAlgorithm covariance_from_string(const std::string& name) {
  if (name == "qr") return CovarianceAlgorithm::kQr;
  if (name == "ceres") return CovarianceAlgorithm::kCeres;
  throw std::invalid_argument("covariance must be 'qr' or 'ceres', got '" + name + "'");
}

std::string to_string(Rotations rotations) { return rotations == Rotations::kEuler ? "euler" : "manifold"; }
std::string to_string(Gauge gauge) { return gauge == Gauge::kFree ? "free" : "fixed"; }
std::string to_string(Loss loss) {
  return loss == Loss::kHuber ? "huber" : loss == Loss::kCauchy ? "cauchy" : "none";
}
std::string to_string(Derivatives derivatives) {
  return derivatives == Derivatives::kAutomatic ? "automatic" : "analytic";
}
std::string to_string(CovarianceAlgorithm covariance) {
  return covariance == CovarianceAlgorithm::kCeres ? "ceres" : "qr";
}

std::vector<std::string> parameter_names(const KinematicModel& model, const std::vector<std::string>& tools) {
  std::vector<std::string> names;
  auto pose = [&](const std::string& prefix) {
    for (const char* c : kRotationNames) names.push_back(prefix + "." + c);
    for (const char* c : kTranslationNames) names.push_back(prefix + "." + c);
  };
  pose("base");
  for (std::size_t k = 0; k < model.dof(); ++k)
    for (const char* c : {kZScrewNames[0], kZScrewNames[1], kXScrewNames[0], kXScrewNames[1]})
      names.push_back("joint" + std::to_string(k + 1) + "." + c);
  for (const std::string& t : tools) pose("tool." + t);
  return names;
}

std::vector<std::vector<std::size_t>> group_positions(const std::vector<Observation>& observations,
                                                      const std::vector<double>& weights) {
  require(weights.size() == observations.size(),
          "group_positions: " + std::to_string(weights.size()) + " weights for " +
              std::to_string(observations.size()) + " observations; pass one weight per observation");
  std::map<std::vector<double>, std::size_t> position_of;  // controls -> index into `positions`
  std::vector<std::vector<std::size_t>> positions;
  for (std::size_t i = 0; i < observations.size(); ++i) {
    if (!(weights[i] > 0.0)) continue;
    const auto [it, inserted] = position_of.try_emplace(observations[i].controls, positions.size());
    if (inserted) positions.emplace_back();
    positions[it->second].push_back(i);
  }
  return positions;
}

namespace {

// ---- the stages of optimize(), in the order it runs them ----------------------------------------

void validate_problem(const KinematicModel& start, const std::vector<Observation>& observations,
                      const OptimizeOptions& options) {
  validate_options(options);
  start.validate();
  const std::size_t J = start.dof();
  if (J > 16) throw std::invalid_argument("optimize handles up to 16 joints, the model has " + std::to_string(J));
  require(options.gauge == Gauge::kFree || J >= 2,
          "gauge='fixed' needs at least two joints (it holds d and gamma_offset of the first joint and all of the "
          "last); use gauge='free' for a one-joint model");
  require(!observations.empty(), "no observations: pass at least one measured point");
}

/// The observations as the cost sees them: each point's weight times its tool's weight, and the
/// tools with a point of positive weight, in name order (the order of their parameter blocks).
struct WeightedObservations {
  std::vector<double> weight;
  std::vector<std::string> tools;
  std::map<std::string, int> tool_index;  // into `tools`
};

WeightedObservations weigh_observations(const KinematicModel& start, const std::vector<Observation>& observations,
                                        const OptimizeOptions& options) {
  const std::size_t J = start.dof();
  for (const auto& [name, w] : options.tool_weights) {
    start.tool(name);  // throws, naming the known tools
    if (!(std::isfinite(w) && w >= 0.0))
      throw std::invalid_argument("tool weight of '" + name + "' must be finite and >= 0, got " + fmt(w));
  }
  WeightedObservations weighted;
  weighted.weight.resize(observations.size());
  for (std::size_t i = 0; i < observations.size(); ++i) {
    // Messages are built only on failure: this loop runs over every point of a full grid.
    const Observation& o = observations[i];
    auto fail = [i](const std::string& what) {
      throw std::invalid_argument("observation " + std::to_string(i) + ": " + what);
    };
    if (o.controls.size() != J)
      fail(std::to_string(o.controls.size()) + " control values, but the model has " + std::to_string(J) + " joints");
    for (double q : o.controls)
      if (!std::isfinite(q)) fail("a control angle is NaN or Inf; pass radians");
    if (start.tools.find(o.tool) == start.tools.end()) {
      try {
        start.tool(o.tool);
      } catch (const std::invalid_argument& e) {
        fail(e.what());
      }
    }
    if (!o.local.allFinite()) fail("local point contains NaN or Inf");
    if (!o.measured.allFinite()) fail("measured point contains NaN or Inf");
    if (!(std::isfinite(o.weight) && o.weight >= 0.0)) fail("weight must be finite and >= 0, got " + fmt(o.weight));
    const auto tw = options.tool_weights.find(o.tool);
    weighted.weight[i] = o.weight * (tw == options.tool_weights.end() ? 1.0 : tw->second);
    if (weighted.weight[i] > 0.0) weighted.tool_index.emplace(o.tool, 0);
  }
  require(!weighted.tool_index.empty(), "every observation has weight 0; nothing to fit");
  for (auto& [name, index] : weighted.tool_index) {
    index = static_cast<int>(weighted.tools.size());
    weighted.tools.push_back(name);
  }
  return weighted;
}

/// The parameter blocks of eq. 99 in their Ceres order: base rotation and translation, the two
/// screws of each joint, then rotation and translation of each observed tool. Ceres keeps
/// pointers into `blocks`: it is never resized after make_parameter_blocks.
struct ParameterBlocks {
  std::vector<Block> blocks;
  std::size_t num_joints = 0;
  std::size_t first_tool = 0;
  Block& z_screw(std::size_t k) { return blocks[2 + 2 * k]; }
  Block& x_screw(std::size_t k) { return blocks[3 + 2 * k]; }
  const Block& z_screw(std::size_t k) const { return blocks[2 + 2 * k]; }
  const Block& x_screw(std::size_t k) const { return blocks[3 + 2 * k]; }
  std::size_t tool_rotation_index(int t) const { return first_tool + 2 * static_cast<std::size_t>(t); }
  Block& tool_rotation(int t) { return blocks[tool_rotation_index(t)]; }
};

void add_pose_blocks(std::vector<Block>& blocks, const std::string& prefix, const Eigen::Matrix4d& M,
                     const OptimizeOptions& options) {
  Block r;
  r.prefix = prefix;
  r.name = prefix + ".rotation";
  r.kind = Kind::kRotation;
  const Mat3 R = M.topLeftCorner<3, 3>();
  if (options.rotations == Rotations::kEuler) {
    const Vec3 e = rotation_to_euler_zyx(R);
    for (int i = 0; i < 3; ++i) {
      r.values[i] = e(i);
      r.bound[i] = options.rotation_bound;
    }
  } else {
    r.chart.origin = R;  // omega = 0
  }
  blocks.push_back(r);
  Block t;
  t.prefix = prefix;
  t.name = prefix + ".translation";
  for (int i = 0; i < 3; ++i) {
    t.values[i] = M(i, 3);
    t.bound[i] = options.translation_bound;
  }
  blocks.push_back(t);
}

ParameterBlocks make_parameter_blocks(const KinematicModel& start, const std::vector<std::string>& tools,
                                      const OptimizeOptions& options) {
  ParameterBlocks pb;
  pb.num_joints = start.dof();
  pb.blocks.reserve(2 + 2 * pb.num_joints + 2 * tools.size());
  add_pose_blocks(pb.blocks, "base", start.base, options);
  for (std::size_t k = 0; k < pb.num_joints; ++k) {
    const DHJoint& j = start.joints[k];
    Block z, x;
    z.prefix = x.prefix = "joint" + std::to_string(k + 1);
    z.name = z.prefix + ".z";
    x.name = x.prefix + ".x";
    z.kind = Kind::kZScrew;
    x.kind = Kind::kXScrew;
    z.size = x.size = kScrewBlockSize;
    z.values = {j.d, j.gamma_offset, 0.0};
    x.values = {j.a, j.alpha, 0.0};
    z.bound = x.bound = {options.translation_bound, options.rotation_bound, kInf};
    pb.blocks.push_back(z);
    pb.blocks.push_back(x);
  }
  pb.first_tool = pb.blocks.size();
  for (const std::string& t : tools) add_pose_blocks(pb.blocks, "tool." + t, start.tool(t), options);
  return pb;
}

/// With the Euler parametrisation, hold the angle whose two companions best span the observable
/// rotations (those perpendicular to `axis`): the largest smallest singular value of their
/// projected axes. Next to the gimbal lock all three choices are poor (two axes nearly
/// coincide); that is the parametrisation's defect, which rotations='manifold' does not have.
int euler_angle_to_hold(const Block& rotation, const Vec3& axis) {
  const Vec3 e(rotation.values[0], rotation.values[1], rotation.values[2]);
  const Vec3 line = euler_zyx_to_rotation(e(0), e(1), e(2)) * axis;
  const Mat3 A = (Mat3::Identity() - line * line.transpose()) * euler_generator(e);
  int c = 0;
  double best = -1.0;
  for (int i = 0; i < 3; ++i) {
    Eigen::Matrix<double, 3, 2> rest;
    rest << A.col((i + 1) % 3), A.col((i + 2) % 3);
    const double quality = Eigen::JacobiSVD<Eigen::Matrix<double, 3, 2>>(rest).singularValues()(1);
    if (quality > best) {
      best = quality;
      c = i;
    }
  }
  return c;
}

/// Holds what a tool's observed points leave unobservable in its rotation (see Gauge::kFixed).
void hold_unobserved_tool_rotation(Block& rot, const ToolSpread& spread, Rotations mode,
                                   std::vector<std::string>& held) {
  if (spread.kind == ToolSpread::kSinglePoint) {
    rot.hold();
    held.push_back(rot.name + " (gauge: one tool point observed; its rotation trades off against the translation)");
    return;
  }
  if (spread.kind != ToolSpread::kCollinear) return;
  std::ostringstream axis;
  axis.precision(6);
  axis << "(" << spread.axis.x() << ", " << spread.axis.y() << ", " << spread.axis.z() << ")";
  if (mode == Rotations::kManifold) {
    // A 2-dimensional chart: no subset manifold (which would cost a dynamic-size product per
    // residual block and evaluation).
    rot.chart.basis = basis_with_third_axis(spread.axis);
    rot.chart.dim = rot.size = 2;
    held.push_back(rot.name + " about its local axis " + axis.str() + " (gauge: the observed tool points are collinear)");
  } else {
    const int c = euler_angle_to_hold(rot, spread.axis);
    rot.held[c] = true;
    held.push_back(component_name(rot, c) + " (gauge: the observed tool points are collinear along " + axis.str() +
                   ", the rotation about that line is unobservable)");
  }
}

/// Gauge::kFixed: holds d_1, gamma_offset_1, the whole last joint and the unobservable tool
/// rotations. Returns what was held, for OptimizeResult::held.
std::vector<std::string> fix_gauge(ParameterBlocks& pb, const std::vector<Observation>& observations,
                                   const WeightedObservations& weighted, Rotations mode) {
  std::vector<std::string> held;
  const std::size_t J = pb.num_joints;
  pb.z_screw(0).hold();
  held.push_back("joint1.d, joint1.gamma_offset (gauge: the base translation along and rotation about z_1 "
                 "duplicate them)");
  pb.z_screw(J - 1).hold();
  pb.x_screw(J - 1).hold();
  held.push_back(pb.z_screw(J - 1).prefix +
                 " (gauge: Tz(d) Rz(gamma_offset) commute with the joint rotation and Tx(a) Rx(alpha) are absorbed "
                 "by the tools)");
  for (int t = 0; t < static_cast<int>(weighted.tools.size()); ++t) {
    std::vector<Vec3> points;
    for (std::size_t i = 0; i < observations.size(); ++i)
      if (weighted.weight[i] > 0.0 && observations[i].tool == weighted.tools[t]) points.push_back(observations[i].local);
    hold_unobserved_tool_rotation(pb.tool_rotation(t), tool_spread(points), mode, held);
  }
  return held;
}

/// OptimizeOptions::constant: holds the named parameters and groups, appending them to `held`.
void hold_constants(ParameterBlocks& pb, const OptimizeOptions& options, const std::vector<std::string>& tools,
                    std::vector<std::string>& held) {
  for (const std::string& name : options.constant) {
    bool found = false;
    for (Block& b : pb.blocks) {
      if (name == b.prefix || name == b.name) {
        b.hold();
        found = true;
        continue;
      }
      for (int i = 0; i < b.reported_size(); ++i) {
        if (name != component_name(b, i)) continue;
        if (b.kind == Kind::kRotation && options.rotations == Rotations::kManifold)
          throw std::invalid_argument("'" + name + "' is an Euler angle; with rotations='manifold' hold the whole "
                                      "rotation ('" + b.name + "') or use rotations='euler'");
        b.held[i] = true;
        found = true;
      }
    }
    if (!found) {
      std::string known = "base, base.rotation, base.translation, base.tx, joint1, joint1.d, joint1.alpha";
      for (const std::string& t : tools) known += ", tool." + t + ", tool." + t + ".rotation, tool." + t + ".tz";
      throw std::invalid_argument("constant: unknown parameter or group '" + name +
                                  "'; use names like " + known + " (tools must have observations)");
    }
    held.push_back(name + " (constant)");
  }
}

void require_start_inside_bounds(const ParameterBlocks& pb) {
  for (const Block& b : pb.blocks)
    for (int i = 0; i < b.size; ++i) {
      if (b.held[i] || !(std::abs(b.values[i]) > b.bound[i])) continue;
      const bool length = is_length(b, i);
      throw std::invalid_argument(
          "start model: " + component_name(b, i) + " = " + fmt(b.values[i]) + (length ? " m" : " rad") +
          " is outside the bound [" + fmt(-b.bound[i]) + ", " + fmt(b.bound[i]) + "]" + (length ? " m" : " rad") +
          "; start inside the bounds or widen " + (length ? "translation_bound" : "rotation_bound"));
    }
}

/// Generalised least squares: L^-1 of each position's covariance Sigma_p = L L^T (empty without
/// position_covariances).
std::vector<Eigen::MatrixXd> whitening_matrices(const OptimizeOptions& options,
                                                const std::vector<std::vector<std::size_t>>& positions) {
  std::vector<Eigen::MatrixXd> whitening;
  if (options.position_covariances.empty()) return whitening;
  require(options.loss == Loss::kNone,
          "position_covariances need loss='none': a robust loss acts on single points, the covariance on a "
          "whole position");
  const std::size_t P = positions.size();
  require(options.position_covariances.size() == P,
          "position_covariances has " + std::to_string(options.position_covariances.size()) +
              " matrices, but the observations of positive weight have " + std::to_string(P) + " control positions");
  whitening.reserve(P);
  for (std::size_t p = 0; p < P; ++p) {
    const Eigen::MatrixXd& C = options.position_covariances[p];
    const Eigen::Index m = 3 * static_cast<Eigen::Index>(positions[p].size());
    const std::string which = "position_covariances[" + std::to_string(p) + "]";
    require(C.rows() == m && C.cols() == m, which + " must be " + std::to_string(m) + " x " + std::to_string(m) +
                                                " (3 per point of that position), got " + std::to_string(C.rows()) +
                                                " x " + std::to_string(C.cols()));
    require(C.allFinite(), which + " contains NaN or Inf");
    // Symmetric to round-off of its largest entry (it is usually assembled from products).
    require((C - C.transpose()).cwiseAbs().maxCoeff() <= kCovarianceSymmetryTolerance * C.cwiseAbs().maxCoeff(),
            which + " is not symmetric");
    const Eigen::LLT<Eigen::MatrixXd> llt(C);
    require(llt.info() == Eigen::Success,
            which + " is not positive definite; give every direction some noise (e.g. an isotropic floor)");
    whitening.push_back(llt.matrixL().solve(Eigen::MatrixXd::Identity(m, m)));
  }
  return whitening;
}

std::unique_ptr<ceres::LossFunction> make_loss(const OptimizeOptions& options) {
  if (options.loss == Loss::kHuber) return std::make_unique<ceres::HuberLoss>(options.loss_scale);
  if (options.loss == Loss::kCauchy) return std::make_unique<ceres::CauchyLoss>(options.loss_scale);
  return nullptr;
}

/// A residual block kept for the Jacobian at the solution: its cost function (owned by the
/// problem) and the indices into ParameterBlocks::blocks of its parameter blocks.
struct ResidualBlock {
  const ceres::CostFunction* cost = nullptr;
  std::vector<int> blocks;
};

/// Everything add_residual_blocks reads besides the problem it fills.
struct ResidualInputs {
  const std::vector<Observation>& observations;
  const WeightedObservations& weighted;
  const std::vector<std::vector<std::size_t>>& positions;
  const std::vector<Eigen::MatrixXd>& whitening;
  ceres::LossFunction* loss;
  const OptimizeOptions& options;
};

/// One PositionCost over the observations `members` (all at `controls`), whitened if
/// `sqrt_information` is given, added to `problem`.
ResidualBlock add_residual_block(ceres::Problem& problem, ParameterBlocks& pb, const ResidualInputs& in,
                                 const std::vector<double>& controls, const std::vector<std::size_t>& members,
                                 const Eigen::MatrixXd* sqrt_information) {
  const int T = static_cast<int>(in.weighted.tools.size());
  PositionBlock block;
  block.rotations = in.options.rotations;
  block.controls = controls;
  block.base_chart = pb.blocks[0].chart;
  std::vector<int> local_tool(T, -1);
  block.points.reserve(members.size());
  block.tool_charts.reserve(T);
  std::vector<int> index = {0, 1};
  index.reserve(2 + 2 * pb.num_joints + 2 * T);
  for (std::size_t k = 0; k < 2 * pb.num_joints; ++k) index.push_back(static_cast<int>(2 + k));
  for (std::size_t i : members) {
    const Observation& o = in.observations[i];
    const int t = in.weighted.tool_index.at(o.tool);
    if (local_tool[t] < 0) {
      local_tool[t] = block.num_tools++;
      block.tool_charts.push_back(pb.tool_rotation(t).chart);
      index.push_back(static_cast<int>(pb.tool_rotation_index(t)));
      index.push_back(static_cast<int>(pb.tool_rotation_index(t) + 1));
    }
    block.points.push_back({local_tool[t], o.local, o.measured, std::sqrt(in.weighted.weight[i])});
  }
  std::vector<double*> params(index.size());
  for (std::size_t k = 0; k < index.size(); ++k) params[k] = pb.blocks[index[k]].values.data();
  std::unique_ptr<ceres::CostFunction> cost = make_position_cost(std::move(block), in.options.derivatives);
  if (sqrt_information) cost = whiten(std::move(cost), *sqrt_information);
  ResidualBlock kept{cost.get(), std::move(index)};
  problem.AddResidualBlock(cost.release(), in.loss, params);
  return kept;
}

/// One residual block per control position, or per point with a robust loss (so one gross point
/// does not discount the others of its position).
std::vector<ResidualBlock> add_residual_blocks(ceres::Problem& problem, ParameterBlocks& pb,
                                               const ResidualInputs& in) {
  std::vector<ResidualBlock> residual_blocks;
  for (std::size_t p = 0; p < in.positions.size(); ++p) {
    const std::vector<std::size_t>& members = in.positions[p];
    const std::vector<double>& controls = in.observations[members.front()].controls;
    if (in.loss) {
      for (std::size_t i : members) residual_blocks.push_back(add_residual_block(problem, pb, in, controls, {i}, nullptr));
    } else {
      residual_blocks.push_back(add_residual_block(problem, pb, in, controls, members,
                                                   in.whitening.empty() ? nullptr : &in.whitening[p]));
    }
  }
  return residual_blocks;
}

/// What the solver moves: the held components as constant blocks or subset manifolds, the bounds
/// of the others, and the column of each free component in the Jacobian.
struct FreeParameters {
  std::vector<std::unique_ptr<ceres::Manifold>> manifolds;  // owned here, used by the problem
  std::vector<double*> blocks;                               // non-constant blocks
  int count = 0;                                             // tangent dimensions
  std::vector<std::array<int, 3>> column;                    // per block and component; -1 if held
};

FreeParameters hold_and_bound(ceres::Problem& problem, ParameterBlocks& pb) {
  FreeParameters free;
  for (Block& b : pb.blocks) {
    double* p = b.values.data();
    if (b.constant()) {
      problem.SetParameterBlockConstant(p);
      continue;
    }
    if (b.num_held() > 0) {
      std::vector<int> fixed;
      for (int i = 0; i < b.size; ++i)
        if (b.held[i]) fixed.push_back(i);
      free.manifolds.push_back(std::make_unique<ceres::SubsetManifold>(b.size, fixed));
      problem.SetManifold(p, free.manifolds.back().get());
    }
    for (int i = 0; i < b.size; ++i) {
      if (b.held[i] || !std::isfinite(b.bound[i])) continue;
      problem.SetParameterLowerBound(p, i, -b.bound[i]);
      problem.SetParameterUpperBound(p, i, b.bound[i]);
    }
    free.blocks.push_back(p);
    free.count += b.size - b.num_held();
  }
  if (free.count == 0)
    throw std::invalid_argument("every parameter is held (gauge and constant); nothing to optimise. To evaluate "
                                "a model, pass max_iterations=0");
  free.column.assign(pb.blocks.size(), {-1, -1, -1});
  int c = 0;
  for (std::size_t bi = 0; bi < pb.blocks.size(); ++bi)
    for (int i = 0; i < pb.blocks[bi].size; ++i)
      if (!pb.blocks[bi].held[i]) free.column[bi][i] = c++;
  return free;
}

ceres::Solver::Summary solve(ceres::Problem& problem, const OptimizeOptions& options) {
  ceres::Solver::Options so;
  so.trust_region_strategy_type = ceres::LEVENBERG_MARQUARDT;
  so.linear_solver_type = ceres::DENSE_NORMAL_CHOLESKY;
  so.initial_trust_region_radius = kInitialTrustRegionRadius;
  so.max_num_iterations = options.max_iterations;
  so.function_tolerance = options.function_tolerance;
  so.gradient_tolerance = options.gradient_tolerance;
  so.parameter_tolerance = options.parameter_tolerance;
  so.num_threads = options.num_threads;
  // Ceres follows every step of a bounded problem by a projected line search, which costs a
  // second Jacobian evaluation per iteration; LM's own step control suffices here (a step that
  // leaves the box is projected onto it, a bad one rejected and the radius shrunk).
  so.max_num_line_search_step_size_iterations = 0;
  so.logging_type = options.verbose ? ceres::PER_MINIMIZER_ITERATION : ceres::SILENT;
  so.minimizer_progress_to_stdout = options.verbose;
  std::unique_ptr<ForwardingCallback> callback;
  if (options.callback) {
    callback = std::make_unique<ForwardingCallback>(options.callback);
    so.callbacks.push_back(callback.get());
  }
  ceres::Solver::Summary summary;
  ceres::Solve(so, &problem, &summary);
  if (callback && callback->error()) std::rethrow_exception(callback->error());
  if (options.verbose) std::cout << summary.BriefReport() << std::endl;
  return summary;
}

KinematicModel refined_model(const KinematicModel& start, const ParameterBlocks& pb,
                             const std::vector<std::string>& tools, Rotations mode) {
  auto pose = [&](std::size_t rot) {
    Eigen::Matrix4d M = Eigen::Matrix4d::Identity();
    M.topLeftCorner<3, 3>() = block_rotation(pb.blocks[rot], mode);
    M.topRightCorner<3, 1>() = Eigen::Map<const Vec3>(pb.blocks[rot + 1].values.data());
    return M;
  };
  KinematicModel model = start;
  model.base = pose(0);
  for (std::size_t k = 0; k < pb.num_joints; ++k) {
    const auto &z = pb.z_screw(k).values, &x = pb.x_screw(k).values;
    model.joints[k] = DHJoint{z[0], z[1], x[0], x[1]};
  }
  for (int t = 0; t < static_cast<int>(tools.size()); ++t) model.tools[tools[t]] = pose(pb.tool_rotation_index(t));
  return model;
}

/// The parameters in table form (Euler angles), and for each manifold rotation block the map
/// d(Euler angles) / d(chart coordinates), 3 x chart.dim, that carries its covariance there.
struct EulerTable {
  Eigen::VectorXd parameters;
  std::vector<Eigen::MatrixXd> to_euler;  // per block; empty unless a manifold rotation
};

EulerTable euler_table(const ParameterBlocks& pb, Rotations mode, int num_reported) {
  EulerTable table;
  table.parameters.resize(num_reported);
  table.to_euler.resize(pb.blocks.size());
  int offset = 0;
  for (std::size_t bi = 0; bi < pb.blocks.size(); ++bi) {
    const Block& b = pb.blocks[bi];
    if (b.kind == Kind::kRotation && mode == Rotations::kManifold) {
      const Eigen::MatrixXd basis = b.chart.basis.leftCols(b.chart.dim);
      const Vec3 w = basis * Eigen::Map<const Eigen::VectorXd>(b.values.data(), b.chart.dim);
      const Mat3 R = b.chart.rotation(b.values.data());
      const Vec3 e = rotation_to_euler_zyx(R);
      table.parameters.segment<3>(offset) = e;
      // Euler rates of the parent-frame rotation R J_r(w) B d omega.
      table.to_euler[bi] = euler_generator(e).inverse() * R * so3_right_jacobian(w) * basis;
    } else {
      for (int i = 0; i < b.size; ++i) table.parameters(offset + i) = b.values[i];
    }
    offset += b.reported_size();
  }
  return table;
}

/// The R factor of the weighted residuals' Jacobian J at the solution, in the solver's
/// coordinates, each point's rows scaled by sqrt(rho'(s)) of the robust loss (the reweighting of
/// iteratively reweighted least squares). Rows are fed in chunks below R and re-triangularised,
/// so the working set stays in cache and the m x n matrix is never stored.
Eigen::MatrixXd jacobian_r_factor(const std::vector<ResidualBlock>& residual_blocks, const ParameterBlocks& pb,
                                  const FreeParameters& free, const ceres::LossFunction* loss) {
  const int n = free.count;
  Eigen::MatrixXd R_factor = Eigen::MatrixXd::Zero(n, n);
  Eigen::MatrixXd chunk(n + kQrChunkRows, n);
  Eigen::HouseholderQR<Eigen::MatrixXd> qr(n + kQrChunkRows, n);
  int filled = 0;
  auto flush = [&] {
    if (filled == 0) return;
    chunk.topRows(n) = R_factor;
    if (filled == kQrChunkRows) {
      qr.compute(chunk);
    } else {
      qr.compute(chunk.topRows(n + filled));
    }
    R_factor = qr.matrixQR().topRows(n).triangularView<Eigen::Upper>();
    filled = 0;
  };
  std::vector<std::vector<double>> scratch;
  std::vector<double*> jac_ptrs;
  std::vector<double> residuals;
  std::vector<const double*> params;
  for (const auto& [cost, index] : residual_blocks) {
    const int m = cost->num_residuals();
    scratch.resize(index.size());
    jac_ptrs.assign(index.size(), nullptr);
    params.clear();
    for (std::size_t k = 0; k < index.size(); ++k) {
      const Block& b = pb.blocks[index[k]];
      params.push_back(b.values.data());
      if (b.constant()) continue;
      scratch[k].resize(static_cast<std::size_t>(m) * b.size);
      jac_ptrs[k] = scratch[k].data();
    }
    residuals.resize(m);
    cost->Evaluate(params.data(), residuals.data(), jac_ptrs.data());
    double row_scale = 1.0;
    if (loss) {
      double rho[3];
      loss->Evaluate(Eigen::Map<const Eigen::VectorXd>(residuals.data(), m).squaredNorm(), rho);
      row_scale = std::sqrt(std::max(0.0, rho[1]));
    }
    for (int r = 0; r < m; ++r) {
      auto row = chunk.row(n + filled);
      row.setZero();
      for (std::size_t k = 0; k < index.size(); ++k) {
        if (!jac_ptrs[k]) continue;
        const Block& b = pb.blocks[index[k]];
        for (int i = 0; i < b.size; ++i)
          if (const int c = free.column[index[k]][i]; c >= 0) row(c) = row_scale * scratch[k][r * b.size + i];
      }
      if (++filled == kQrChunkRows) flush();
    }
  }
  flush();
  return R_factor;
}

/// Rank and condition of J from its singular values (those of R).
void report_singular_values(const Eigen::VectorXd& sv, OptimizeResult& result) {
  result.singular_values.assign(sv.data(), sv.data() + sv.size());
  if (sv.size() == 0) return;
  const double tol = kRankTolerance * sv(0);
  result.rank = static_cast<int>((sv.array() > tol).count());
  result.condition = sv(sv.size() - 1) > 0.0 ? sv(0) / sv(sv.size() - 1) : kInf;
}

/// Why there are no standard deviations, or an empty string if they can be computed.
std::string why_no_standard_deviations(const OptimizeOptions& options, const OptimizeResult& result) {
  if (options.gauge == Gauge::kFree)
    return "no standard deviations with gauge='free': 6 of the 26 parameters are not identifiable";
  if (!options.compute_covariance) return "standard deviations not requested";
  if (result.rank < result.num_parameters)
    return "no standard deviations: the Jacobian has rank " + std::to_string(result.rank) + " < " +
           std::to_string(result.num_parameters) +
           " free parameters (the observations do not determine them; add positions or points)";
  if (result.num_residuals - result.num_parameters <= 0)
    return "no standard deviations: " + std::to_string(result.num_residuals) + " residuals for " +
           std::to_string(result.num_parameters) + " parameters leave no redundancy";
  return "";
}

/// Covariance of each free parameter block in its Ceres coordinates (zeros where held), indexed
/// like the blocks (empty for constant blocks).
using BlockCovariances = std::vector<Eigen::MatrixXd>;

/// (J^T J)^-1 = V S^-2 V^T from the SVD of R = U S V^T.
BlockCovariances covariance_from_qr(const Eigen::JacobiSVD<Eigen::MatrixXd>& svd, const ParameterBlocks& pb,
                                    const FreeParameters& free) {
  const Eigen::VectorXd& sv = svd.singularValues();
  const Eigen::MatrixXd& V = svd.matrixV();
  const Eigen::MatrixXd full = V * sv.array().square().inverse().matrix().asDiagonal() * V.transpose();
  BlockCovariances covariances(pb.blocks.size());
  for (std::size_t bi = 0; bi < pb.blocks.size(); ++bi) {
    const Block& b = pb.blocks[bi];
    if (b.constant()) continue;
    Eigen::MatrixXd C = Eigen::MatrixXd::Zero(b.size, b.size);
    const std::array<int, 3>& column = free.column[bi];
    for (int i = 0; i < b.size; ++i)
      for (int k = 0; k < b.size; ++k)
        if (column[i] >= 0 && column[k] >= 0) C(i, k) = full(column[i], column[k]);
    covariances[bi] = C;
  }
  return covariances;
}

/// The same from ceres::Covariance (DENSE_SVD); std::nullopt if it fails.
std::optional<BlockCovariances> covariance_from_ceres(ceres::Problem& problem, const ParameterBlocks& pb,
                                                      const FreeParameters& free) {
  ceres::Covariance::Options co;
  co.algorithm_type = ceres::DENSE_SVD;
  co.min_reciprocal_condition_number = kRankTolerance * kRankTolerance;
  co.null_space_rank = 0;
  co.num_threads = 1;
  ceres::Covariance covariance(co);
  std::vector<std::pair<const double*, const double*>> pairs;
  for (double* p : free.blocks) pairs.emplace_back(p, p);
  if (!covariance.Compute(pairs, &problem)) return std::nullopt;
  BlockCovariances covariances(pb.blocks.size());
  for (std::size_t bi = 0; bi < pb.blocks.size(); ++bi) {
    const Block& b = pb.blocks[bi];
    if (b.constant()) continue;
    Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor> C(b.size, b.size);
    covariance.GetCovarianceBlock(b.values.data(), b.values.data(), C.data());
    covariances[bi] = Eigen::MatrixXd(C);
  }
  return covariances;
}

/// Standard deviations of the table parameters: the block covariances carried to the Euler
/// angles, scaled by `variance`; 0 for held parameters.
Eigen::VectorXd standard_deviations(const ParameterBlocks& pb, const BlockCovariances& covariances,
                                    const EulerTable& table, Rotations mode, double variance) {
  Eigen::VectorXd deviations = Eigen::VectorXd::Zero(table.parameters.size());
  int offset = 0;
  for (std::size_t bi = 0; bi < pb.blocks.size(); ++bi) {
    const Block& b = pb.blocks[bi];
    if (!b.constant()) {
      Eigen::MatrixXd C = covariances[bi];
      if (b.kind == Kind::kRotation && mode == Rotations::kManifold)
        C = table.to_euler[bi] * C * table.to_euler[bi].transpose();
      for (int i = 0; i < b.reported_size(); ++i) deviations(offset + i) = std::sqrt(std::max(0.0, C(i, i)) * variance);
    }
    offset += b.reported_size();
  }
  return deviations;
}

ceres::Problem::Options problem_options() {
  ceres::Problem::Options o;
  o.loss_function_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
  o.manifold_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
  o.enable_fast_removal = false;
  return o;
}

void report_solve(const ceres::Solver::Summary& summary, OptimizeResult& result) {
  result.initial_cost = summary.initial_cost;
  result.final_cost = summary.final_cost;
  result.iterations = static_cast<int>(summary.iterations.size()) - 1;  // iteration 0 is the start
  result.termination = ceres::TerminationTypeToString(summary.termination_type);
  result.message = summary.message;
  result.solve_time_s = summary.total_time_in_seconds;
}

}  // namespace

OptimizeResult optimize(const KinematicModel& start, const std::vector<Observation>& observations,
                        const OptimizeOptions& options) {
  const auto wall_start = std::chrono::steady_clock::now();
  init_logging();
  validate_problem(start, observations, options);
  const WeightedObservations weighted = weigh_observations(start, observations, options);

  // The parameters of eq. 99, what the gauge and the user hold, and the paper's bounds.
  ParameterBlocks pb = make_parameter_blocks(start, weighted.tools, options);
  std::vector<std::string> held;
  if (options.gauge == Gauge::kFixed) held = fix_gauge(pb, observations, weighted, options.rotations);
  hold_constants(pb, options, weighted.tools, held);
  require_start_inside_bounds(pb);

  // The residuals: one block per control position, whitened for generalised least squares.
  const std::vector<std::vector<std::size_t>> positions = group_positions(observations, weighted.weight);
  const std::vector<Eigen::MatrixXd> whitening = whitening_matrices(options, positions);
  ceres::Problem problem(problem_options());
  for (Block& b : pb.blocks) problem.AddParameterBlock(b.values.data(), b.size);
  const std::unique_ptr<ceres::LossFunction> loss = make_loss(options);
  const std::vector<ResidualBlock> residual_blocks =
      add_residual_blocks(problem, pb, {observations, weighted, positions, whitening, loss.get(), options});
  const FreeParameters free = hold_and_bound(problem, pb);

  OptimizeResult result;
  const ceres::Solver::Summary summary = solve(problem, options);
  report_solve(summary, result);
  result.held = held;
  result.num_parameters = free.count;
  for (const std::vector<std::size_t>& members : positions) result.num_points += static_cast<int>(members.size());
  result.num_residuals = 3 * result.num_points;
  result.num_positions = static_cast<int>(positions.size());
  result.model = refined_model(start, pb, weighted.tools, options.rotations);
  result.parameter_names = parameter_names(start, weighted.tools);
  const EulerTable table = euler_table(pb, options.rotations, static_cast<int>(result.parameter_names.size()));
  result.parameters = table.parameters;

  // Diagnostics from one QR of the Jacobian at the solution: J = Q R, R = U S V^T.
  const Eigen::JacobiSVD<Eigen::MatrixXd> svd(jacobian_r_factor(residual_blocks, pb, free, loss.get()),
                                              Eigen::ComputeFullV);
  report_singular_values(svd.singularValues(), result);
  const int dof_residual = result.num_residuals - result.num_parameters;
  if (dof_residual > 0) result.variance_factor = 2.0 * summary.final_cost / dof_residual;

  // Standard deviations (fixed gauge): a-priori with position covariances, else scaled by the fit.
  if (const std::string why = why_no_standard_deviations(options, result); !why.empty()) {
    result.notes.push_back(why);
  } else {
    const std::optional<BlockCovariances> covariances = options.covariance == CovarianceAlgorithm::kCeres
                                                            ? covariance_from_ceres(problem, pb, free)
                                                            : covariance_from_qr(svd, pb, free);
    const double variance = whitening.empty() ? result.variance_factor : 1.0;
    if (covariances)
      result.standard_deviations = standard_deviations(pb, *covariances, table, options.rotations, variance);
    else
      result.notes.push_back("no standard deviations: ceres::Covariance failed (numerically rank deficient)");
  }
  result.time_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - wall_start).count();
  return result;
}

}  // namespace rtsceres
