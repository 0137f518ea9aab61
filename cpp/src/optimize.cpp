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
#include <sstream>
#include <utility>

#include <Eigen/Dense>
#include <ceres/ceres.h>
#include <glog/logging.h>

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

OptimizeResult optimize(const KinematicModel& start, const std::vector<Observation>& observations,
                        const OptimizeOptions& options) {
  const auto wall_start = std::chrono::steady_clock::now();
  init_logging();
  validate_options(options);
  start.validate();
  const Rotations mode = options.rotations;
  const std::size_t J = start.dof();
  if (J > 16) throw std::invalid_argument("optimize handles up to 16 joints, the model has " + std::to_string(J));
  require(options.gauge == Gauge::kFree || J >= 2,
          "gauge='fixed' needs at least two joints (it holds d and gamma_offset of the first joint and all of the "
          "last); use gauge='free' for a one-joint model");
  require(!observations.empty(), "no observations: pass at least one measured point");

  // ---- tool weights and observations ---------------------------------------------------------
  for (const auto& [name, w] : options.tool_weights) {
    start.tool(name);  // throws, naming the known tools
    if (!(std::isfinite(w) && w >= 0.0))
      throw std::invalid_argument("tool weight of '" + name + "' must be finite and >= 0, got " + fmt(w));
  }
  std::vector<double> weight(observations.size());
  std::map<std::string, int> used;  // observed tools with positive weight, in name order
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
    weight[i] = o.weight * (tw == options.tool_weights.end() ? 1.0 : tw->second);
    if (weight[i] > 0.0) used.emplace(o.tool, 0);
  }
  require(!used.empty(), "every observation has weight 0; nothing to fit");
  std::vector<std::string> tools;
  for (auto& [name, index] : used) {
    index = static_cast<int>(tools.size());
    tools.push_back(name);
  }
  const int T = static_cast<int>(tools.size());

  // ---- parameter blocks of eq. 99 --------------------------------------------------------------
  std::vector<Block> blocks;
  blocks.reserve(2 + 2 * J + 2 * T);  // pointers into it go to Ceres: no reallocation below
  auto add_pose = [&](const std::string& prefix, const Eigen::Matrix4d& M) {
    Block r;
    r.prefix = prefix;
    r.name = prefix + ".rotation";
    r.kind = Kind::kRotation;
    const Mat3 R = M.topLeftCorner<3, 3>();
    if (mode == Rotations::kEuler) {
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
  };
  add_pose("base", start.base);
  for (std::size_t k = 0; k < J; ++k) {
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
    blocks.push_back(z);
    blocks.push_back(x);
  }
  auto z_screw = [&](std::size_t k) -> Block& { return blocks[2 + 2 * k]; };
  auto x_screw = [&](std::size_t k) -> Block& { return blocks[3 + 2 * k]; };
  const std::size_t first_tool_block = blocks.size();
  for (const std::string& t : tools) add_pose("tool." + t, start.tool(t));
  auto tool_rotation_block = [&](int t) -> Block& { return blocks[first_tool_block + 2 * t]; };

  std::vector<std::string> held;
  // ---- gauge -----------------------------------------------------------------------------------
  if (options.gauge == Gauge::kFixed) {
    z_screw(0).hold();
    held.push_back("joint1.d, joint1.gamma_offset (gauge: the base translation along and rotation about z_1 "
                   "duplicate them)");
    z_screw(J - 1).hold();
    x_screw(J - 1).hold();
    held.push_back(z_screw(J - 1).prefix +
                   " (gauge: Tz(d) Rz(gamma_offset) commute with the joint rotation and Tx(a) Rx(alpha) are absorbed "
                   "by the tools)");
    for (int t = 0; t < T; ++t) {
      std::vector<Vec3> points;
      for (std::size_t i = 0; i < observations.size(); ++i)
        if (weight[i] > 0.0 && observations[i].tool == tools[t]) points.push_back(observations[i].local);
      const ToolSpread spread = tool_spread(points);
      Block& rot = tool_rotation_block(t);
      if (spread.kind == ToolSpread::kSinglePoint) {
        rot.hold();
        held.push_back(rot.name + " (gauge: one tool point observed; its rotation trades off against the "
                                  "translation)");
      } else if (spread.kind == ToolSpread::kCollinear) {
        std::ostringstream axis;
        axis.precision(6);
        axis << "(" << spread.axis.x() << ", " << spread.axis.y() << ", " << spread.axis.z() << ")";
        if (mode == Rotations::kManifold) {
          // A 2-dimensional chart: no subset manifold (which would cost a dynamic-size product per
          // residual block and evaluation).
          rot.chart.basis = basis_with_third_axis(spread.axis);
          rot.chart.dim = rot.size = 2;
          held.push_back(rot.name + " about its local axis " + axis.str() +
                         " (gauge: the observed tool points are collinear)");
        } else {
          // Hold the Euler angle whose two companions best span the observable rotations (those
          // perpendicular to the line): the largest smallest singular value of their projected
          // axes. Next to the gimbal lock all three choices are poor (two axes nearly coincide);
          // that is the parametrisation's defect, which rotations='manifold' does not have.
          const Vec3 e(rot.values[0], rot.values[1], rot.values[2]);
          const Vec3 line = euler_zyx_to_rotation(e(0), e(1), e(2)) * spread.axis;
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
          rot.held[c] = true;
          held.push_back(component_name(rot, c) + " (gauge: the observed tool points are collinear along " +
                         axis.str() + ", the rotation about that line is unobservable)");
        }
      }
    }
  }

  // ---- user constants ---------------------------------------------------------------------------
  for (const std::string& name : options.constant) {
    bool found = false;
    for (Block& b : blocks) {
      if (name == b.prefix || name == b.name) {
        b.hold();
        found = true;
        continue;
      }
      for (int i = 0; i < b.reported_size(); ++i) {
        if (name != component_name(b, i)) continue;
        if (b.kind == Kind::kRotation && mode == Rotations::kManifold)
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

  // ---- the start must lie inside the bounds ------------------------------------------------------
  for (const Block& b : blocks)
    for (int i = 0; i < b.size; ++i) {
      if (b.held[i] || !(std::abs(b.values[i]) > b.bound[i])) continue;
      const bool length = is_length(b, i);
      throw std::invalid_argument(
          "start model: " + component_name(b, i) + " = " + fmt(b.values[i]) + (length ? " m" : " rad") +
          " is outside the bound [" + fmt(-b.bound[i]) + ", " + fmt(b.bound[i]) + "]" + (length ? " m" : " rad") +
          "; start inside the bounds or widen " + (length ? "translation_bound" : "rotation_bound"));
    }

  // ---- residual blocks: one per control position (per point with a robust loss) -----------------
  std::map<std::vector<double>, std::vector<std::size_t>> positions;
  std::vector<const std::vector<std::size_t>*> position_order;
  for (std::size_t i = 0; i < observations.size(); ++i) {
    if (weight[i] <= 0.0) continue;
    auto [it, inserted] = positions.try_emplace(observations[i].controls);
    if (inserted) position_order.push_back(&it->second);
    it->second.push_back(i);
  }

  // ---- generalised least squares: whitening L^-1 of each position's covariance -----------------
  std::vector<Eigen::MatrixXd> whitening;
  if (!options.position_covariances.empty()) {
    require(options.loss == Loss::kNone,
            "position_covariances need loss='none': a robust loss acts on single points, the covariance on a "
            "whole position");
    const std::size_t P = position_order.size();
    require(options.position_covariances.size() == P,
            "position_covariances has " + std::to_string(options.position_covariances.size()) +
                " matrices, but the observations of positive weight have " + std::to_string(P) + " control positions");
    whitening.reserve(P);
    for (std::size_t p = 0; p < P; ++p) {
      const Eigen::MatrixXd& C = options.position_covariances[p];
      const Eigen::Index m = 3 * static_cast<Eigen::Index>(position_order[p]->size());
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
  }

  ceres::Problem::Options problem_options;
  problem_options.loss_function_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
  problem_options.manifold_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
  problem_options.enable_fast_removal = false;
  ceres::Problem problem(problem_options);
  for (Block& b : blocks) problem.AddParameterBlock(b.values.data(), b.size);

  std::unique_ptr<ceres::LossFunction> loss;
  if (options.loss == Loss::kHuber) loss = std::make_unique<ceres::HuberLoss>(options.loss_scale);
  if (options.loss == Loss::kCauchy) loss = std::make_unique<ceres::CauchyLoss>(options.loss_scale);

  int num_points = 0;
  // The residual blocks again, for the Jacobian at the solution: cost function and the indices
  // (into `blocks`) of its parameter blocks.
  std::vector<std::pair<const ceres::CostFunction*, std::vector<int>>> residual_blocks;
  auto add_block = [&](const std::vector<double>& controls, const std::vector<std::size_t>& members,
                       const Eigen::MatrixXd* sqrt_information) {
    PositionBlock pb;
    pb.rotations = mode;
    pb.controls = controls;
    pb.base_chart = blocks[0].chart;
    std::vector<int> local_tool(T, -1);
    pb.points.reserve(members.size());
    pb.tool_charts.reserve(T);
    std::vector<int> index = {0, 1};
    index.reserve(2 + 2 * J + 2 * T);
    for (std::size_t k = 0; k < 2 * J; ++k) index.push_back(static_cast<int>(2 + k));
    for (std::size_t i : members) {
      const int t = used.at(observations[i].tool);
      if (local_tool[t] < 0) {
        local_tool[t] = pb.num_tools++;
        pb.tool_charts.push_back(tool_rotation_block(t).chart);
        index.push_back(static_cast<int>(first_tool_block + 2 * t));
        index.push_back(static_cast<int>(first_tool_block + 2 * t + 1));
      }
      pb.points.push_back({local_tool[t], observations[i].local, observations[i].measured, std::sqrt(weight[i])});
    }
    num_points += static_cast<int>(members.size());
    std::vector<double*> params(index.size());
    for (std::size_t k = 0; k < index.size(); ++k) params[k] = blocks[index[k]].values.data();
    std::unique_ptr<ceres::CostFunction> cost = make_position_cost(std::move(pb), options.derivatives);
    if (sqrt_information) cost = whiten(std::move(cost), *sqrt_information);
    residual_blocks.emplace_back(cost.get(), std::move(index));
    problem.AddResidualBlock(cost.release(), loss.get(), params);
  };
  for (std::size_t p = 0; p < position_order.size(); ++p) {
    const std::vector<std::size_t>& members = *position_order[p];
    const std::vector<double>& controls = observations[members.front()].controls;
    if (loss)
      for (std::size_t i : members) add_block(controls, {i}, nullptr);
    else
      add_block(controls, members, whitening.empty() ? nullptr : &whitening[p]);
  }

  // ---- held components and bounds ---------------------------------------------------------------
  std::vector<std::unique_ptr<ceres::Manifold>> manifolds;
  std::vector<double*> free_blocks;
  int num_parameters = 0;
  for (Block& b : blocks) {
    double* p = b.values.data();
    if (b.constant()) {
      problem.SetParameterBlockConstant(p);
      continue;
    }
    if (b.num_held() > 0) {
      std::vector<int> fixed;
      for (int i = 0; i < b.size; ++i)
        if (b.held[i]) fixed.push_back(i);
      manifolds.push_back(std::make_unique<ceres::SubsetManifold>(b.size, fixed));
      problem.SetManifold(p, manifolds.back().get());
    }
    for (int i = 0; i < b.size; ++i) {
      if (b.held[i] || !std::isfinite(b.bound[i])) continue;
      problem.SetParameterLowerBound(p, i, -b.bound[i]);
      problem.SetParameterUpperBound(p, i, b.bound[i]);
    }
    free_blocks.push_back(p);
    num_parameters += b.size - b.num_held();
  }
  if (num_parameters == 0)
    throw std::invalid_argument("every parameter is held (gauge and constant); nothing to optimise. To evaluate "
                                "a model, pass max_iterations=0");
  // Column of each free component in the Jacobian (the solver's tangent space); -1 if held.
  std::vector<std::array<int, 3>> column(blocks.size(), {-1, -1, -1});
  {
    int c = 0;
    for (std::size_t bi = 0; bi < blocks.size(); ++bi)
      for (int i = 0; i < blocks[bi].size; ++i)
        if (!blocks[bi].held[i]) column[bi][i] = c++;
  }

  // ---- solve ---------------------------------------------------------------------------------------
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

  OptimizeResult result;
  result.initial_cost = summary.initial_cost;
  result.final_cost = summary.final_cost;
  result.iterations = static_cast<int>(summary.iterations.size()) - 1;  // iteration 0 is the start
  result.termination = ceres::TerminationTypeToString(summary.termination_type);
  result.message = summary.message;
  result.solve_time_s = summary.total_time_in_seconds;
  result.held = held;
  result.num_parameters = num_parameters;
  result.num_points = num_points;
  result.num_residuals = 3 * num_points;
  result.num_positions = static_cast<int>(positions.size());

  // ---- the refined model -------------------------------------------------------------------------
  auto pose = [&](std::size_t rot) {
    Eigen::Matrix4d M = Eigen::Matrix4d::Identity();
    M.topLeftCorner<3, 3>() = block_rotation(blocks[rot], mode);
    M.topRightCorner<3, 1>() = Eigen::Map<const Vec3>(blocks[rot + 1].values.data());
    return M;
  };
  result.model = start;
  result.model.base = pose(0);
  for (std::size_t k = 0; k < J; ++k) {
    const auto &z = z_screw(k).values, &x = x_screw(k).values;
    result.model.joints[k] = DHJoint{z[0], z[1], x[0], x[1]};
  }
  for (int t = 0; t < T; ++t) result.model.tools[tools[t]] = pose(first_tool_block + 2 * t);

  // ---- table view of the parameters (Euler angles) and the maps of the covariance to it ----------
  result.parameter_names = parameter_names(start, tools);
  const int P = static_cast<int>(result.parameter_names.size());
  result.parameters.resize(P);
  // d(reported values) / d(solver coordinates) of manifold rotations: 3 x chart.dim.
  std::vector<Eigen::MatrixXd> to_euler(blocks.size());
  {
    int offset = 0;
    for (std::size_t bi = 0; bi < blocks.size(); ++bi) {
      const Block& b = blocks[bi];
      if (b.kind == Kind::kRotation && mode == Rotations::kManifold) {
        const Eigen::MatrixXd basis = b.chart.basis.leftCols(b.chart.dim);
        const Vec3 w = basis * Eigen::Map<const Eigen::VectorXd>(b.values.data(), b.chart.dim);
        const Mat3 R = b.chart.rotation(b.values.data());
        const Vec3 e = rotation_to_euler_zyx(R);
        result.parameters.segment<3>(offset) = e;
        // Euler rates of the parent-frame rotation R J_r(w) B d omega.
        to_euler[bi] = euler_generator(e).inverse() * R * so3_right_jacobian(w) * basis;
      } else {
        for (int i = 0; i < b.size; ++i) result.parameters(offset + i) = b.values[i];
      }
      offset += b.reported_size();
    }
  }

  // ---- Jacobian at the solution: rank, condition and (fixed gauge) covariance from one QR ------------
  // The weighted residuals' Jacobian J in the solver's coordinates, each point's rows scaled by
  // sqrt(rho'(s)) of the robust loss (the reweighting of iteratively reweighted least squares).
  // Only its R factor is kept: rows are fed in chunks below R and re-triangularised, so the
  // working set stays in cache and the m x n matrix is never stored.
  const int n = num_parameters;
  Eigen::MatrixXd R_factor = Eigen::MatrixXd::Zero(n, n);
  {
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
        const Block& b = blocks[index[k]];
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
          const Block& b = blocks[index[k]];
          for (int i = 0; i < b.size; ++i)
            if (const int c = column[index[k]][i]; c >= 0) row(c) = row_scale * scratch[k][r * b.size + i];
        }
        if (++filled == kQrChunkRows) flush();
      }
    }
    flush();
  }
  // J = Q R, R = U S V^T: the singular values of J, and (J^T J)^-1 = V S^-2 V^T.
  const Eigen::JacobiSVD<Eigen::MatrixXd> svd(R_factor, Eigen::ComputeFullV);
  const Eigen::VectorXd sv = svd.singularValues();
  result.singular_values.assign(sv.data(), sv.data() + sv.size());
  if (sv.size() > 0) {
    const double tol = kRankTolerance * sv(0);
    result.rank = static_cast<int>((sv.array() > tol).count());
    result.condition = sv(sv.size() - 1) > 0.0 ? sv(0) / sv(sv.size() - 1) : kInf;
  }

  // ---- standard deviations (fixed gauge) ------------------------------------------------------------
  const int dof_residual = result.num_residuals - num_parameters;
  if (dof_residual > 0) result.variance_factor = 2.0 * summary.final_cost / dof_residual;
  if (options.gauge == Gauge::kFree) {
    result.notes.push_back("no standard deviations with gauge='free': 6 of the 26 parameters are not identifiable");
  } else if (!options.compute_covariance) {
    result.notes.push_back("standard deviations not requested");
  } else if (result.rank < num_parameters) {
    result.notes.push_back("no standard deviations: the Jacobian has rank " + std::to_string(result.rank) + " < " +
                           std::to_string(num_parameters) +
                           " free parameters (the observations do not determine them; add positions or points)");
  } else if (dof_residual <= 0) {
    result.notes.push_back("no standard deviations: " + std::to_string(result.num_residuals) + " residuals for " +
                           std::to_string(num_parameters) + " parameters leave no redundancy");
  } else {
    // The noise is known with position covariances (a-priori), estimated from the fit otherwise.
    const double variance = whitening.empty() ? result.variance_factor : 1.0;
    // Covariance block of a free parameter block, in its Ceres coordinates (zeros where held).
    std::function<Eigen::MatrixXd(std::size_t)> block_covariance;
    std::unique_ptr<ceres::Covariance> covariance;
    Eigen::MatrixXd full;
    bool ok = true;
    if (options.covariance == CovarianceAlgorithm::kCeres) {
      ceres::Covariance::Options co;
      co.algorithm_type = ceres::DENSE_SVD;
      co.min_reciprocal_condition_number = kRankTolerance * kRankTolerance;
      co.null_space_rank = 0;
      co.num_threads = 1;
      covariance = std::make_unique<ceres::Covariance>(co);
      std::vector<std::pair<const double*, const double*>> pairs;
      for (double* p : free_blocks) pairs.emplace_back(p, p);
      ok = covariance->Compute(pairs, &problem);
      block_covariance = [&](std::size_t bi) {
        const Block& b = blocks[bi];
        Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor> C(b.size, b.size);
        covariance->GetCovarianceBlock(b.values.data(), b.values.data(), C.data());
        return Eigen::MatrixXd(C);
      };
    } else {
      const Eigen::MatrixXd& V = svd.matrixV();
      full = V * sv.array().square().inverse().matrix().asDiagonal() * V.transpose();
      block_covariance = [&](std::size_t bi) {
        const Block& b = blocks[bi];
        Eigen::MatrixXd C = Eigen::MatrixXd::Zero(b.size, b.size);
        for (int i = 0; i < b.size; ++i)
          for (int k = 0; k < b.size; ++k)
            if (column[bi][i] >= 0 && column[bi][k] >= 0) C(i, k) = full(column[bi][i], column[bi][k]);
        return C;
      };
    }
    if (!ok) {
      result.notes.push_back("no standard deviations: ceres::Covariance failed (numerically rank deficient)");
    } else {
      result.standard_deviations = Eigen::VectorXd::Zero(P);
      int offset = 0;
      for (std::size_t bi = 0; bi < blocks.size(); ++bi) {
        const Block& b = blocks[bi];
        if (!b.constant()) {
          Eigen::MatrixXd C = block_covariance(bi);
          if (b.kind == Kind::kRotation && mode == Rotations::kManifold) C = to_euler[bi] * C * to_euler[bi].transpose();
          for (int i = 0; i < b.reported_size(); ++i)
            result.standard_deviations(offset + i) = std::sqrt(std::max(0.0, C(i, i)) * variance);
        }
        offset += b.reported_size();
      }
    }
  }
  result.time_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - wall_start).count();
  return result;
}

}  // namespace rtsceres
