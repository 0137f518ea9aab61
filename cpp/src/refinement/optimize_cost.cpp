#include "refinement/optimize_cost.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <stdexcept>
#include <utility>

#include <Eigen/Geometry>
#include <ceres/dynamic_autodiff_cost_function.h>
#include <ceres/rotation.h>

#include "kinematics/so3_series.hpp"
#include "rtsceres/errors.hpp"
#include "refinement/position_chain.hpp"
#include "refinement/reading_cache.hpp"
#include "sensors/sensor_terms.hpp"

namespace rtsceres {
using namespace detail;
namespace {

/// require() with a literal message: the checks run per position and point, and a std::string
/// argument would be built (and allocated) on every call, not only when one fails.
void require(bool condition, const char* message) {
  if (!condition) throw std::invalid_argument(message);
}

using Mat3 = Eigen::Matrix3d;
using Vec3 = Eigen::Vector3d;
using RowMajorMap = Eigen::Map<Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>>;

// Parameters per pass of the automatic differentiation (Jet width).
constexpr int kAutodiffStride = 16;

}  // namespace

namespace detail {

namespace {

void compute_rotation_and_generator(Rotations mode, const RotationChart& chart, const double* p, Mat3* R, Mat3* G) {
  if (mode == Rotations::kEuler) {
    const double ca = std::cos(p[0]), sa = std::sin(p[0]);
    const double cb = std::cos(p[1]), sb = std::sin(p[1]);
    const double cg = std::cos(p[2]), sg = std::sin(p[2]);
    // Rz(gamma) Ry(beta) Rx(alpha), eq. 83.
    *R << cg * cb, cg * sb * sa - sg * ca, cg * sb * ca + sg * sa,  //
        sg * cb, sg * sb * sa + cg * ca, sg * sb * ca - cg * sa,    //
        -sb, cb * sa, cb * ca;
    // d/dalpha turns about Rz Ry e_x, d/dbeta about Rz e_y, d/dgamma about e_z.
    *G << cg * cb, -sg, 0.0, sg * cb, cg, 0.0, -sb, 0.0, 1.0;
    return;
  }
  // R = R_0 Exp(w), w = B omega. d omega turns the body frame by J_r(w) B d omega, i.e. the
  // parent frame by R J_r(w) B d omega = R_0 J_l(w) B d omega, since Exp(w) J_r(w) = J_l(w).
  // With dim = 2 only the first two columns of G are meaningful.
  const Vec3 w = chart.dim == 3 ? Vec3(chart.basis * Eigen::Map<const Vec3>(p))
                                : Vec3(chart.basis.col(0) * p[0] + chart.basis.col(1) * p[1]);
  const double t2 = w.squaredNorm();
  double a, b, c;
  so3_coefficients(t2, &a, &b, &c);
  const Mat3 W = hat(w);
  const Mat3 W2 = w * w.transpose() - t2 * Mat3::Identity();
  *R = chart.origin * (Mat3::Identity() + a * W + b * W2);
  *G = chart.origin * (Mat3::Identity() + b * W + c * W2) * chart.basis;
}

/// A rotation block's R and G by its exact inputs (mode, dim, the block's values, the chart's
/// origin and basis), remembered per thread as the readings' inversions are (reading_cache.hpp):
/// every position of a pass evaluates the base and each tool rotation at the same values.
constexpr std::size_t kRotationKey = 2 + 3 + 9 + 9;

struct RotationEntry {
  double key[kRotationKey];
  bool valid = false;
  Mat3 R, G;
};

thread_local ReadingCache<RotationEntry> rotation_cache;

}  // namespace

void rotation_and_generator(Rotations mode, const RotationChart& chart, const double* p, Mat3* R, Mat3* G) {
  double key[kRotationKey] = {};
  const bool manifold = mode != Rotations::kEuler;
  const int size = manifold ? chart.dim : 3;
  key[0] = manifold ? 1.0 : 0.0;
  key[1] = size;
  for (int i = 0; i < size; ++i) key[2 + i] = p[i];
  if (manifold) {
    Eigen::Map<Mat3>(key + 5) = chart.origin;
    Eigen::Map<Mat3>(key + 14) = chart.basis;
  }
  bool hit = false;
  RotationEntry& e = lookup(rotation_cache, key, kRotationKey, [](const RotationEntry&) { return true; }, &hit);
  if (!hit) {
    compute_rotation_and_generator(mode, chart, p, &e.R, &e.G);
    std::copy(key, key + kRotationKey, e.key);
    e.valid = true;
  }
  *R = e.R;
  if (G) *G = e.G;
}

bool true_controls(const PositionBlock& block, const SensorBlockIndex& index, double const* const* parameters,
                   PositionChain* c) {
  const int J = static_cast<int>(block.controls.size());
  const SensorLayout& S = block.sensors;
  for (int k = 0; k < J; ++k) {
    c->psi[k] = block.controls[k];
    c->psi_denominator[k] = 1.0;
    if (index.harmonic.empty() || index.harmonic[k].empty()) continue;
    std::array<const double*, kMaxHarmonics> coefficients;  // the first hb.size() are set below
    const std::vector<int>& hb = index.harmonic[k];
    if (hb.size() > coefficients.size()) return false;
    for (std::size_t i = 0; i < hb.size(); ++i) coefficients[i] = parameters[hb[i]];
    if (!detail::cached_encoder_true_angle(S.encoder_harmonics[k], coefficients.data(), block.controls[k], &c->psi[k],
                                           &c->psi_denominator[k], c->harmonic_partial[k][0].data()))
      return false;
  }
  return true;
}

void forward_pass(double const* const* parameters, int J, PositionChain* c) {
  c->z_axis.resize(3, J);
  c->z_origin.resize(3, J);
  c->x_axis.resize(3, J);
  c->x_origin.resize(3, J);
  Mat3 R = c->R_base;
  Vec3 t = c->t_base;
  for (int k = 0; k < J; ++k) {
    const double* zs = parameters[2 + 2 * k];  // (d, gamma_offset)
    const double* xs = parameters[3 + 2 * k];  // (a, alpha)
    const Vec3 z = R.col(2);
    const Vec3 oz = t + zs[0] * z;
    const double g = c->psi[k] + zs[1];
    const double cg = std::cos(g), sg = std::sin(g);
    const Vec3 x = cg * R.col(0) + sg * R.col(1);
    const Vec3 y = cg * R.col(1) - sg * R.col(0);
    const Vec3 ox = oz + xs[0] * x;
    const double ca = std::cos(xs[1]), sa = std::sin(xs[1]);
    R.col(0) = x;
    R.col(1) = ca * y + sa * z;
    R.col(2) = ca * z - sa * y;
    t = ox;
    c->z_axis.col(k) = z;
    c->z_origin.col(k) = oz;
    c->x_axis.col(k) = x;
    c->x_origin.col(k) = ox;
  }
  c->R_flange = R;
  c->t_flange = t;
}

ToolFrame tool_frame(const PositionBlock& block, const PositionChain& c, double const* const* parameters, int J,
                     int tool, bool jacobians) {
  const RotationChart identity_chart;
  ToolFrame f;
  f.rot_block = 2 + 2 * J + 2 * tool;
  Mat3 R_tool, G_tool;
  rotation_and_generator(block.rotations, block.rotations == Rotations::kManifold ? block.tool_charts[tool] : identity_chart,
                         parameters[f.rot_block], &R_tool, jacobians ? &G_tool : nullptr);
  const Vec3 t_tool = Eigen::Map<const Vec3>(parameters[f.rot_block + 1]);
  f.R_world = c.R_flange * R_tool;
  f.t_world = c.t_flange + c.R_flange * t_tool;
  if (jacobians) f.H_tool = c.R_flange * G_tool;
  return f;
}

bool reading_point(const PositionBlock& block, const SensorBlockIndex& index, double const* const* parameters,
                   const PointObservation& pt, bool jacobians, ReadingPoint* r) {
  const SensorLayout& S = block.sensors;
  r->local = pt.local;
  if (pt.source == PointSource::kEdmReading) {
    // The EDM's true distances need its terms once per point; the cyclic block may be absent.
    const double* edm_scale = index.edm_scale >= 0 ? parameters[index.edm_scale] : nullptr;
    const double* edm_cyclic = index.edm_cyclic >= 0 ? parameters[index.edm_cyclic] : nullptr;
    double d = 0.0;   // written by the cache on success
    if (!detail::cached_edm_true_distance(edm_scale, edm_cyclic, S.cyclic_wavelength, pt.distance, &d, &r->edm_denominator,
                                          r->edm_phase))
      return false;
    r->local = Vec3(0.0, 0.0, d);
  } else if (pt.source == PointSource::kPixel) {
    if (!detail::cached_pixel_point(parameters[index.radial[pt.tool]], parameters[index.tangential[pt.tool]], pt.normalized,
                            pt.distance, &r->local, jacobians ? &r->d_local_lens : nullptr))
      return false;
  }
  return true;
}

}  // namespace detail

Mat3 RotationChart::rotation(const double* omega) const {
  Vec3 w = basis.col(0) * omega[0] + basis.col(1) * omega[1];
  if (dim == 3) w += basis.col(2) * omega[2];
  return origin * so3_exp(w);
}

bool SensorLayout::empty() const {
  for (const auto& h : encoder_harmonics)
    if (!h.empty()) return false;
  if (edm) return false;
  for (char d : distortion)
    if (d) return false;
  return true;
}

int rotation_block_size(Rotations rotations, const RotationChart& chart) {
  return rotations == Rotations::kManifold ? chart.dim : 3;
}

// -------------------------------------------------------------------------------------------
// Analytic derivatives
// -------------------------------------------------------------------------------------------

PositionCost::PositionCost(PositionBlock block) : block_(std::move(block)) {
  const int J = static_cast<int>(block_.controls.size());
  if (J < 1 || J > kMaxJoints)
    throw std::invalid_argument("a position block needs 1 to " + std::to_string(kMaxJoints) + " joints, got " +
                                std::to_string(J));
  require(block_.num_tools >= 1, "a position block needs at least one tool");
  require(!block_.points.empty(), "a position block needs at least one point");
  const bool manifold = block_.rotations == Rotations::kManifold;
  if (manifold) {
    require(static_cast<int>(block_.tool_charts.size()) == block_.num_tools,
            "a manifold position block needs one rotation chart per tool");
    require(block_.base_chart.dim == 2 || block_.base_chart.dim == 3, "a rotation chart has dimension 2 or 3");
    for (const RotationChart& c : block_.tool_charts)
      require(c.dim == 2 || c.dim == 3, "a rotation chart has dimension 2 or 3");
  }
  for (const PointObservation& pt : block_.points)
    require(pt.tool >= 0 && pt.tool < block_.num_tools, "point tool index out of range");
  set_num_residuals(3 * static_cast<int>(block_.points.size()));
  std::vector<int32_t>* sizes = mutable_parameter_block_sizes();
  // Every block's size pushed below, allocated once (a grid makes thousands of these).
  std::size_t blocks = 2 + 2 * J + 4 * static_cast<std::size_t>(block_.num_tools) + 2;
  for (const std::vector<int>& joint : block_.sensors.encoder_harmonics) blocks += joint.size();
  sizes->reserve(blocks);
  sizes->push_back(rotation_block_size(block_.rotations, block_.base_chart));
  sizes->push_back(kTranslationBlockSize);
  for (int k = 0; k < 2 * J; ++k) sizes->push_back(kScrewBlockSize);
  const RotationChart full;
  for (int t = 0; t < block_.num_tools; ++t) {
    sizes->push_back(rotation_block_size(block_.rotations, manifold ? block_.tool_charts[t] : full));
    sizes->push_back(kTranslationBlockSize);
  }
  // The sensor blocks (SensorLayout order).
  const SensorLayout& S = block_.sensors;
  require(S.encoder_harmonics.empty() || static_cast<int>(S.encoder_harmonics.size()) == J,
          "a position block's encoder harmonics are given for every joint or for none");
  index_.harmonic.resize(S.encoder_harmonics.size());
  for (std::size_t k = 0; k < S.encoder_harmonics.size(); ++k)
    for (int h : S.encoder_harmonics[k]) {
      require(h >= 1, "encoder harmonics are >= 1");
      index_.harmonic[k].push_back(static_cast<int>(sizes->size()));
      sizes->push_back(kHarmonicBlockSize);
    }
  if (S.edm) {
    index_.edm_scale = static_cast<int>(sizes->size());
    sizes->push_back(kEdmScaleBlockSize);
    if (S.cyclic_wavelength > 0.0) {
      index_.edm_cyclic = static_cast<int>(sizes->size());
      sizes->push_back(kEdmCyclicBlockSize);
    }
  }
  require(S.distortion.empty() || static_cast<int>(S.distortion.size()) == block_.num_tools,
          "a position block's distortion flags are given for every tool or for none");
  index_.radial.assign(block_.num_tools, -1);
  index_.tangential.assign(block_.num_tools, -1);
  for (int t = 0; t < static_cast<int>(S.distortion.size()); ++t) {
    if (!S.distortion[t]) continue;
    index_.radial[t] = static_cast<int>(sizes->size());
    sizes->push_back(kRadialBlockSize);
    index_.tangential[t] = static_cast<int>(sizes->size());
    sizes->push_back(kTangentialBlockSize);
  }
  for (const PointObservation& pt : block_.points) {
    if (pt.source == PointSource::kEdmReading) require(S.edm, "an EDM-reading point needs the block's EDM terms");
    if (pt.source == PointSource::kPixel)
      require(index_.radial[pt.tool] >= 0, "a pixel point needs the lens terms of its tool");
  }
}

bool PositionCost::point_sees(int j, int b) const {
  const int J = static_cast<int>(block_.controls.size());
  const PointObservation& pt = block_.points[j];
  const int first_tool = 2 + 2 * J;
  if (b < first_tool) return true;  // base and joints
  if (b < first_tool + 2 * block_.num_tools) return (b - first_tool) / 2 == pt.tool;
  for (const std::vector<int>& joint : index_.harmonic)
    if (std::find(joint.begin(), joint.end(), b) != joint.end()) return true;
  if (b == index_.edm_scale || b == index_.edm_cyclic) return pt.source == PointSource::kEdmReading;
  if (b == index_.radial[pt.tool] || b == index_.tangential[pt.tool]) return pt.source == PointSource::kPixel;
  return false;  // another tool's lens blocks
}

namespace {

using PointRows = Eigen::Map<Eigen::Matrix<double, 3, Eigen::Dynamic, Eigen::RowMajor>>;

/// Rows 3j..3j+2 of parameter block `block`'s Jacobian, row-major.
PointRows rows_of(double** jacobians, int j, int block, int size) {
  return PointRows(jacobians[block] + 3 * j * size, 3, size);
}

/// Point j's rows (weight s, reference-frame point p) of the base, joint and encoder blocks.
void chain_rows(const PositionChain& c, const SensorBlockIndex& index, const std::vector<int32_t>& sizes, int J, int j,
                double s, const Vec3& p, double** jacobians) {
  if (jacobians[0]) {
    const Vec3 u = p - c.t_base;
    auto Jb = rows_of(jacobians, j, 0, sizes[0]);
    for (int col = 0; col < sizes[0]; ++col) Jb.col(col) = s * c.G_base.col(col).cross(u);
  }
  if (jacobians[1]) rows_of(jacobians, j, 1, 3) = s * Mat3::Identity();
  for (int k = 0; k < J; ++k) {
    const Vec3 z = c.z_axis.col(k);
    const Vec3 turn = z.cross(p - c.z_origin.col(k));  // d p / d psi_k: rotation about z_k
    if (jacobians[2 + 2 * k]) {
      auto Jz = rows_of(jacobians, j, 2 + 2 * k, 2);
      Jz.col(0) = s * z;     // d: translation along z_k
      Jz.col(1) = s * turn;  // gamma_offset: rotation about z_k
    }
    if (jacobians[3 + 2 * k]) {
      auto Jx = rows_of(jacobians, j, 3 + 2 * k, 2);
      const Vec3 x = c.x_axis.col(k);
      Jx.col(0) = s * x;                               // a: translation along x_k
      Jx.col(1) = s * x.cross(p - c.x_origin.col(k));  // alpha: rotation about x_k
    }
    // Encoder harmonics: the point turns about z_k with psi_k.
    if (index.harmonic.empty()) continue;
    for (std::size_t i = 0; i < index.harmonic[k].size(); ++i) {
      const int b = index.harmonic[k][i];
      if (!jacobians[b]) continue;
      auto Jh = rows_of(jacobians, j, b, kHarmonicBlockSize);
      Jh.col(0) = (s * c.harmonic_partial[k][i][0]) * turn;
      Jh.col(1) = (s * c.harmonic_partial[k][i][1]) * turn;
    }
  }
}

/// Point j's rows of its tool's rotation and translation blocks (u_tool: tool origin -> point).
void tool_rows(const PositionChain& c, const ToolFrame& f, const std::vector<int32_t>& sizes, int j, double s,
               const Vec3& u_tool, double** jacobians) {
  if (jacobians[f.rot_block]) {
    auto Jr = rows_of(jacobians, j, f.rot_block, sizes[f.rot_block]);
    for (int col = 0; col < sizes[f.rot_block]; ++col) Jr.col(col) = s * f.H_tool.col(col).cross(u_tool);
  }
  if (jacobians[f.rot_block + 1]) rows_of(jacobians, j, f.rot_block + 1, 3) = s * c.R_flange;
}

/// Point j's rows of the EDM or lens blocks its readings see.
void reading_rows(const SensorBlockIndex& index, const ToolFrame& f, const PointObservation& pt,
                  const ReadingPoint& r, int j, double s, double** jacobians) {
  if (pt.source == PointSource::kEdmReading) {
    // d d / d c = -(d e / d c) / (1 + e'(d)); the point moves along the tool's z.
    const Vec3 along = (-s / r.edm_denominator) * f.R_world.col(2);
    const double d_true = r.local.z();
    if (jacobians[index.edm_scale]) rows_of(jacobians, j, index.edm_scale, 1) = along * (kPpm * d_true);
    if (index.edm_cyclic >= 0 && jacobians[index.edm_cyclic]) {
      auto Jc = rows_of(jacobians, j, index.edm_cyclic, 2);
      Jc.col(0) = along * r.edm_phase[0];
      Jc.col(1) = along * r.edm_phase[1];
    }
  } else if (pt.source == PointSource::kPixel) {
    const Eigen::Matrix<double, 3, 5> Jl = s * f.R_world * r.d_local_lens;
    if (jacobians[index.radial[pt.tool]]) rows_of(jacobians, j, index.radial[pt.tool], 3) = Jl.leftCols<3>();
    if (jacobians[index.tangential[pt.tool]]) rows_of(jacobians, j, index.tangential[pt.tool], 2) = Jl.rightCols<2>();
  }
}

}  // namespace

bool PositionCost::Evaluate(double const* const* parameters, double* residuals, double** jacobians) const {
  const int J = static_cast<int>(block_.controls.size());
  const int n = static_cast<int>(block_.points.size());
  const int rows = 3 * n;
  const RotationChart identity_chart;
  const std::vector<int32_t>& sizes = parameter_block_sizes();

  PositionChain chain;
  if (!true_controls(block_, index_, parameters, &chain)) return false;
  // Base.
  rotation_and_generator(block_.rotations, block_.rotations == Rotations::kManifold ? block_.base_chart : identity_chart,
                         parameters[0], &chain.R_base, jacobians ? &chain.G_base : nullptr);
  chain.t_base = Eigen::Map<const Vec3>(parameters[1]);
  forward_pass(parameters, J, &chain);

  if (jacobians) {
    // Tool and sensor blocks only see some of the points: clear them first.
    for (int b = 2 + 2 * J; b < static_cast<int>(sizes.size()); ++b)
      if (double* jac = jacobians[b]) std::fill(jac, jac + rows * sizes[b], 0.0);
  }

  for (int tool = 0; tool < block_.num_tools; ++tool) {
    const ToolFrame frame = tool_frame(block_, chain, parameters, J, tool, jacobians != nullptr);
    for (int j = 0; j < n; ++j) {
      const PointObservation& pt = block_.points[j];
      if (pt.tool != tool) continue;
      const double s = pt.sqrt_weight;
      ReadingPoint reading;
      if (!reading_point(block_, index_, parameters, pt, jacobians != nullptr, &reading)) return false;
      const Vec3 u_tool = frame.R_world * reading.local;  // tool origin -> point
      const Vec3 p = frame.t_world + u_tool;
      Eigen::Map<Vec3>(residuals + 3 * j) = s * (p - pt.measured);
      if (!jacobians) continue;
      chain_rows(chain, index_, sizes, J, j, s, p, jacobians);
      tool_rows(chain, frame, sizes, j, s, u_tool, jacobians);
      reading_rows(index_, frame, pt, reading, j, s, jacobians);
    }
  }
  return true;
}

// -------------------------------------------------------------------------------------------
// Automatic derivatives: the same residuals written once for any scalar type
// -------------------------------------------------------------------------------------------

namespace {

struct PositionResidual {
  PositionResidual(PositionBlock block, SensorBlockIndex index) : block_(std::move(block)), index_(std::move(index)) {}

  template <typename T>
  Eigen::Matrix<T, 3, 3> rotation(const RotationChart& chart, const T* p) const {
    Eigen::Matrix<T, 3, 3> R;
    if (block_.rotations == Rotations::kEuler) {
      using std::cos;
      using std::sin;
      const T ca = cos(p[0]), sa = sin(p[0]), cb = cos(p[1]), sb = sin(p[1]), cg = cos(p[2]), sg = sin(p[2]);
      R << cg * cb, cg * sb * sa - sg * ca, cg * sb * ca + sg * sa,  //
          sg * cb, sg * sb * sa + cg * ca, sg * sb * ca - cg * sa,    //
          -sb, cb * sa, cb * ca;
      return R;
    }
    Eigen::Matrix<T, 3, 1> w = chart.basis.col(0).cast<T>() * p[0] + chart.basis.col(1).cast<T>() * p[1];
    if (chart.dim == 3) w += chart.basis.col(2).cast<T>() * p[2];
    Eigen::Matrix<T, 3, 3> E;
    ceres::AngleAxisToRotationMatrix(w.data(), ceres::ColumnMajorAdapter3x3(E.data()));
    return chart.origin.cast<T>() * E;
  }

  template <typename T>
  bool operator()(T const* const* parameters, T* residuals) const {
    using std::cos;
    using std::sin;
    using Vec = Eigen::Matrix<T, 3, 1>;
    const int J = static_cast<int>(block_.controls.size());
    const RotationChart identity_chart;
    const bool manifold = block_.rotations == Rotations::kManifold;
    const SensorLayout& S = block_.sensors;
    // True control angles: Newton in double, then one Newton step in T (sensor_terms.hpp).
    std::vector<T> psi(J);
    for (int k = 0; k < J; ++k) {
      psi[k] = T(block_.controls[k]);
      if (index_.harmonic.empty() || index_.harmonic[k].empty()) continue;
      const std::vector<int>& hb = index_.harmonic[k];
      std::vector<const T*> c(hb.size());
      std::vector<std::array<double, 2>> c0(hb.size());
      std::vector<const double*> c0p(hb.size());
      for (std::size_t i = 0; i < hb.size(); ++i) {
        c[i] = parameters[hb[i]];
        c0[i] = {plain(c[i][0]), plain(c[i][1])};
        c0p[i] = c0[i].data();
      }
      double x0, den;
      if (!encoder_true_angle(S.encoder_harmonics[k], c0p.data(), block_.controls[k], &x0, &den)) return false;
      psi[k] = T(x0) - (T(x0) + encoder_error(S.encoder_harmonics[k], c.data(), x0) - T(block_.controls[k])) / den;
    }
    const T* edm_scale = index_.edm_scale >= 0 ? parameters[index_.edm_scale] : nullptr;
    const T* edm_cyclic = index_.edm_cyclic >= 0 ? parameters[index_.edm_cyclic] : nullptr;
    const Eigen::Matrix<T, 3, 3> R_base = rotation(manifold ? block_.base_chart : identity_chart, parameters[0]);
    const Eigen::Map<const Vec> t_base(parameters[1]);
    for (std::size_t j = 0; j < block_.points.size(); ++j) {
      const PointObservation& pt = block_.points[j];
      const int rot_block = 2 + 2 * J + 2 * pt.tool;
      const Eigen::Matrix<T, 3, 3> R_tool =
          rotation(manifold ? block_.tool_charts[pt.tool] : identity_chart, parameters[rot_block]);
      Vec local = pt.local.cast<T>();
      if (pt.source == PointSource::kEdmReading) {
        const double s0 = plain(edm_scale[0]);
        const double cyc0[2] = {edm_cyclic ? plain(edm_cyclic[0]) : 0.0, edm_cyclic ? plain(edm_cyclic[1]) : 0.0};
        double d0, den;
        if (!edm_true_distance(&s0, edm_cyclic ? cyc0 : nullptr, S.cyclic_wavelength, pt.distance, &d0, &den))
          return false;
        local = Vec(T(0.0), T(0.0),
                    T(d0) - (T(d0) + edm_error(edm_scale, edm_cyclic, S.cyclic_wavelength, d0) - T(pt.distance)) / den);
      } else if (pt.source == PointSource::kPixel) {
        const T* radial = parameters[index_.radial[pt.tool]];
        const T* tangential = parameters[index_.tangential[pt.tool]];
        const double r0[3] = {plain(radial[0]), plain(radial[1]), plain(radial[2])};
        const double t0[2] = {plain(tangential[0]), plain(tangential[1])};
        const LensDistortion L = lens(r0, t0);
        Eigen::Vector2d x0;
        if (!L.try_undistort(pt.normalized, &x0)) return false;
        const Eigen::Matrix<T, 2, 1> x =
            x0.cast<T>() - L.jacobian(x0).inverse().cast<T>() * (distort(radial, tangential, x0) - pt.normalized.cast<T>());
        const Vec v(x(0), x(1), T(1.0));
        local = (T(pt.distance) / v.norm()) * v;
      }
      // Eq. 10 right to left: v <- M_T x, then v <- Tz(d) Rz(psi + o) Tx(a) Rx(alpha) v per joint.
      Vec v = R_tool * local + Eigen::Map<const Vec>(parameters[rot_block + 1]);
      for (int k = J - 1; k >= 0; --k) {
        const T* zs = parameters[2 + 2 * k];  // (d, gamma_offset)
        const T* xs = parameters[3 + 2 * k];  // (a, alpha)
        const T ca = cos(xs[1]), sa = sin(xs[1]);
        const T y = ca * v.y() - sa * v.z();
        const T z = sa * v.y() + ca * v.z();
        const T x = v.x() + xs[0];
        const T g = psi[k] + zs[1];
        const T cg = cos(g), sg = sin(g);
        v = Vec(cg * x - sg * y, sg * x + cg * y, z + zs[0]);
      }
      Eigen::Map<Vec>(residuals + 3 * j) = T(pt.sqrt_weight) * (R_base * v + t_base - pt.measured.cast<T>());
    }
    return true;
  }

  const PositionBlock block_;
  const SensorBlockIndex index_;
};

}  // namespace

std::unique_ptr<ceres::CostFunction> make_position_cost(PositionBlock block, Derivatives derivatives) {
  if (derivatives == Derivatives::kAnalytic) return std::make_unique<PositionCost>(std::move(block));
  // Validate through the analytic class (same rules), then build the autodiff twin.
  const PositionCost check(block);
  auto cost = std::make_unique<ceres::DynamicAutoDiffCostFunction<PositionResidual, kAutodiffStride>>(
      new PositionResidual(std::move(block), check.sensor_blocks()));
  for (const int32_t size : check.parameter_block_sizes()) cost->AddParameterBlock(size);
  cost->SetNumResiduals(check.num_residuals());
  return cost;
}

namespace {

class WhitenedCost final : public ceres::CostFunction {
 public:
  WhitenedCost(std::unique_ptr<ceres::CostFunction> inner, Eigen::MatrixXd sqrt_information)
      : inner_(std::move(inner)), S_(std::move(sqrt_information)) {
    set_num_residuals(inner_->num_residuals());
    *mutable_parameter_block_sizes() = inner_->parameter_block_sizes();
  }

  bool Evaluate(double const* const* parameters, double* residuals, double** jacobians) const override {
    using RowMajor = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
    const int m = num_residuals();
    const std::vector<int32_t>& sizes = parameter_block_sizes();
    // Per call, not per object: Ceres may evaluate one block from several threads.
    Eigen::VectorXd r(m);
    std::vector<RowMajor> J;
    std::vector<double*> jac;
    if (jacobians) {
      J.resize(sizes.size());
      jac.assign(sizes.size(), nullptr);
      for (std::size_t k = 0; k < sizes.size(); ++k)
        if (jacobians[k]) {
          J[k].resize(m, sizes[k]);
          jac[k] = J[k].data();
        }
    }
    if (!inner_->Evaluate(parameters, r.data(), jacobians ? jac.data() : nullptr)) return false;
    Eigen::Map<Eigen::VectorXd>(residuals, m).noalias() = S_ * r;
    if (jacobians)
      for (std::size_t k = 0; k < sizes.size(); ++k)
        if (jacobians[k]) Eigen::Map<RowMajor>(jacobians[k], m, sizes[k]).noalias() = S_ * J[k];
    return true;
  }

 private:
  const std::unique_ptr<ceres::CostFunction> inner_;
  const Eigen::MatrixXd S_;
};

}  // namespace

std::unique_ptr<ceres::CostFunction> whiten(std::unique_ptr<ceres::CostFunction> cost, Eigen::MatrixXd sqrt_information) {
  require(cost != nullptr, "whiten needs a cost function");
  const int m = cost->num_residuals();
  require(sqrt_information.rows() == m && sqrt_information.cols() == m,
          "the whitening matrix must be " + std::to_string(m) + " x " + std::to_string(m) + " (the residuals), got " +
              std::to_string(sqrt_information.rows()) + " x " + std::to_string(sqrt_information.cols()));
  require(sqrt_information.allFinite(), "the whitening matrix contains NaN or Inf");
  return std::make_unique<WhitenedCost>(std::move(cost), std::move(sqrt_information));
}

}  // namespace rtsceres
