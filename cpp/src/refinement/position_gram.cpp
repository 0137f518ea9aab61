// PositionCost::AddGram: the normal equations of a refinement position's rows from the moments
// of its points, without forming the rows (optimize_cost.hpp).
#include <algorithm>
#include <array>
#include <cstddef>
#include <memory>
#include <vector>

#include <Eigen/Geometry>

#include "refinement/gram_update.hpp"
#include "refinement/moment_rows.hpp"
#include "refinement/optimize_cost.hpp"
#include "refinement/position_chain.hpp"
#include "refinement/reading_cache.hpp"
#include "sensors/sensor_terms.hpp"

namespace rtsceres {

using namespace detail;

namespace detail {

/// A Gram column that is affine in u (a point from its tool's origin): the rows of a point of
/// weight s are s (a x u + w) (`rotation`) or s w, i.e. s L q with L = [hat(a) w], q = (u, 1).
struct AffineColumn {
  int g;
  bool rotation;  // else a = 0
  Vec3 a, w;
  Vec3 v, p3;  // of P = L M (M the moments of q): hat_dual(P) and P.col(3)
};

}  // namespace detail

struct GramSums::Scratch {
  std::vector<AffineColumn> columns;  // the first `count` are a tool's
  std::size_t count = 0;
  std::vector<int> g;
  std::vector<double> soa;
  // The rows of a tool's row products (moment_rows.hpp): x by row, count and start of each.
  std::vector<double> x;
  std::vector<std::size_t> row_count;
  std::vector<double*> row;
};

namespace {

using Mat34 = Eigen::Matrix<double, 3, 4>;

/// For X (3 x 4), v with <X.leftCols<3>(), hat(a)> = a . v (Frobenius product): the products of
/// a rotation column's a x u part with anything reduce to a dot product with v.
Vec3 hat_dual(const Mat34& X) { return Vec3(X(2, 1) - X(1, 2), X(0, 2) - X(2, 0), X(1, 0) - X(0, 1)); }


/// The moments of one tool's points at a position (q = (u, 1), r the weighted residual) and,
/// for the EDM's and the lens's columns, which are not affine in u, the same of their rows.
struct ToolMoments {
  Eigen::Matrix4d M = Eigen::Matrix4d::Zero();  // sum s^2 q q^T
  Mat34 R = Mat34::Zero();                      // sum s r q^T
  double rr = 0.0;                              // sum |r|^2
  // EDM readings: the rows of column e are s f_e z_tool (scale, cyclic cos, cyclic sin).
  bool edm = false;
  Eigen::Matrix<double, 4, 3> edm_q = Eigen::Matrix<double, 4, 3>::Zero();  // col e: sum s^2 f_e q
  Eigen::Matrix3d edm_edm = Eigen::Matrix3d::Zero();                       // sum s^2 f_e f_e'
  Eigen::Matrix3d edm_r = Eigen::Matrix3d::Zero();                         // col e: sum s f_e r
  // Pixels: the rows of lens column l are s g_l, g_l = R_tool D_l, D = d local / d lens: the
  // moments in the tool's frame, from what the pixel's cache entry holds of D (with R_tool
  // orthonormal, u x g_l = R_tool (local x D_l) and g_l . g_l' = D_l . D_l').
  bool pixel = false;
  Eigen::Matrix<double, 3, 5> lens_cross = Eigen::Matrix<double, 3, 5>::Zero();  // sum s^2 local x D_l
  Eigen::Matrix<double, 3, 5> lens_sum = Eigen::Matrix<double, 3, 5>::Zero();    // sum s^2 D_l
  Eigen::Matrix<double, 5, 5> lens_lens = Eigen::Matrix<double, 5, 5>::Zero();   // sum s^2 D^T D
  Eigen::Matrix<double, 5, 1> lens_r = Eigen::Matrix<double, 5, 1>::Zero();      // sum s g_l . r
};

/// Adds v to the lower triangle of G (row-major, width columns) at (i, j) or (j, i).
inline void add_lower(double* G, int width, int i, int j, double v) {
  G[static_cast<std::size_t>(std::max(i, j)) * width + std::min(i, j)] += v;
}

/// The Gram column of component i of block b (-1: none, also for an absent block b < 0).
inline int gram_column(const int* const* column, int b, int i) { return b >= 0 && column[b] ? column[b][i] : -1; }

/// The moments of tool `tool`'s points at the position; false if a reading cannot be inverted.
bool tool_moments(const PositionBlock& block, const SensorBlockIndex& index, double const* const* parameters,
                  const ToolFrame& frame, int tool, ToolMoments* m) {
  for (const PointObservation& pt : block.points) {
    if (pt.tool != tool) continue;
    const double s = pt.sqrt_weight, s2 = s * s;
    ReadingPoint reading;
    const PixelEntry* lens = nullptr;  // a pixel's cache entry, valid until the next lookup
    if (pt.source == PointSource::kPixel) {
      lens = pixel_entry(parameters[index.radial[tool]], parameters[index.tangential[tool]], pt.normalized, pt.distance,
                         true);
      if (!lens->ok) return false;
      reading.local = Eigen::Map<const Vec3>(lens->local);
    } else if (!reading_point(block, index, parameters, pt, false, &reading)) {
      return false;
    }
    const Vec3 u = frame.R_world * reading.local;  // tool origin -> point
    const Vec3 r = s * ((frame.t_world + u) - pt.measured);
    const Eigen::Vector4d q(u.x(), u.y(), u.z(), 1.0);
    m->M.noalias() += (s2 * q) * q.transpose();
    m->R.noalias() += (s * r) * q.transpose();
    m->rr += r.squaredNorm();
    if (pt.source == PointSource::kEdmReading) {
      // d d / d c = -(d e / d c) / (1 + e'(d)) along the tool's z (reading_rows).
      m->edm = true;
      Eigen::Vector3d f(-(kPpm * reading.local.z()) / reading.edm_denominator, 0.0, 0.0);
      if (index.edm_cyclic >= 0) {
        f(1) = -reading.edm_phase[0] / reading.edm_denominator;
        f(2) = -reading.edm_phase[1] / reading.edm_denominator;
      }
      m->edm_q.noalias() += (s2 * q) * f.transpose();
      m->edm_edm.noalias() += (s2 * f) * f.transpose();
      m->edm_r.noalias() += (s * r) * f.transpose();
    } else if (lens) {
      m->pixel = true;
      const Eigen::Map<const Eigen::Matrix<double, 3, 5>> D(lens->d_local);
      m->lens_cross.noalias() += s2 * Eigen::Map<const Eigen::Matrix<double, 3, 5>>(lens->lens_cross);
      m->lens_sum.noalias() += s2 * D;
      m->lens_lens.noalias() += s2 * Eigen::Map<const Eigen::Matrix<double, 5, 5>>(lens->lens_gram);
      m->lens_r.noalias() += D.transpose() * (s * (frame.R_world.transpose() * r));
    }
  }
  return true;
}

/// The columns affine in u of a tool's points, as chain_rows and tool_rows write them (p - o =
/// u + (t_world - o)): the base, the joints, the encoder terms, the tool.
void affine_columns(const PositionBlock& block, const SensorBlockIndex& index, const std::vector<int32_t>& sizes,
                    const PositionChain& chain, const ToolFrame& frame, const int* const* column, GramSums::Scratch* out) {
  const int J = static_cast<int>(block.controls.size());
  const Vec3 origin = frame.t_world;
  std::size_t most = sizes[0] + 3 + 4 * J + sizes[frame.rot_block] + 3;  // written in place, without push_back
  for (const std::vector<int>& joint : index.harmonic) most += 2 * joint.size();
  if (out->columns.size() < most) out->columns.resize(most);
  AffineColumn* const columns = out->columns.data();
  std::size_t& n = out->count;
  n = 0;
  const auto rotation = [&](int b, int i, const Vec3& a, const Vec3& w) {
    if (const int g = gram_column(column, b, i); g >= 0) {
      AffineColumn& c = columns[n++];
      c.g = g;
      c.rotation = true;
      c.a = a;
      c.w = w;
    }
  };
  const auto translation = [&](int b, int i, const Vec3& w) {
    if (const int g = gram_column(column, b, i); g >= 0) {
      AffineColumn& c = columns[n++];
      c.g = g;
      c.rotation = false;
      c.a.setZero();
      c.w = w;
    }
  };
  for (int i = 0; i < sizes[0]; ++i) rotation(0, i, chain.G_base.col(i), chain.G_base.col(i).cross(origin - chain.t_base));
  for (int i = 0; i < 3; ++i) translation(1, i, Vec3::Unit(i));
  for (int k = 0; k < J; ++k) {
    const Vec3 z = chain.z_axis.col(k), x = chain.x_axis.col(k);
    const Vec3 zw = z.cross(origin - chain.z_origin.col(k));
    translation(2 + 2 * k, 0, z);
    rotation(2 + 2 * k, 1, z, zw);
    translation(3 + 2 * k, 0, x);
    rotation(3 + 2 * k, 1, x, x.cross(origin - chain.x_origin.col(k)));
    if (index.harmonic.empty()) continue;
    for (std::size_t i = 0; i < index.harmonic[k].size(); ++i) {  // the point turns about z_k
      const int b = index.harmonic[k][i];
      const std::array<double, 2>& h = chain.harmonic_partial[k][i];
      rotation(b, 0, h[0] * z, h[0] * zw);
      rotation(b, 1, h[1] * z, h[1] * zw);
    }
  }
  for (int i = 0; i < sizes[frame.rot_block]; ++i) rotation(frame.rot_block, i, frame.H_tool.col(i), Vec3::Zero());
  for (int i = 0; i < 3; ++i) translation(frame.rot_block + 1, i, chain.R_flange.col(i));
}

/// The slots of a tool's products in its GramSums columns: the affine columns, then the EDM's
/// (scale, cyclic cos, cyclic sin), the lens's (k1, k2, k3, p1, p2), r.
constexpr std::size_t kEdmSlot = 0, kLensSlot = 3, kExtraSlots = 8;

/// The portable variant of the row products (moment_rows.hpp), which the compiler vectorises
/// for the baseline instruction set.
void moment_rows_generic(const double* aw, std::size_t stride, const double* x, const std::size_t* count,
                         double* const* row, std::size_t n) {
  for (std::size_t t = 0; t < n; ++t) {
    const double* const xt = x + kMomentComponents * t;
    double* const out = row[t];
    for (std::size_t d = 0; d < count[t]; ++d)
      out[d] += aw[d] * xt[0] + aw[stride + d] * xt[1] + aw[2 * stride + d] * xt[2] + aw[3 * stride + d] * xt[3] +
                aw[4 * stride + d] * xt[4] + aw[5 * stride + d] * xt[5];
  }
}

/// The row products' variant of the instruction-set choice (set_pose_kernel): AVX2 where the
/// Gram update runs its AVX2 variant.
MomentRowsKernel selected_moment_rows() {
#if defined(RTSCERES_X86_KERNELS)
  if (selected_gram_update() == &gram_update_avx2) return &moment_rows_avx2;
#endif
  return &moment_rows_generic;
}

/// Every product of a tool's rows at a position from its moments `m`, into `sums`: those of an
/// affine column d with anything are (a_d, w_d) . x for an x of the other column (the affine
/// c's: <L_d, L_c M> = a_d . hat_dual(L_c M) + w_d . (L_c M).col(3)).
void add_products(const ToolMoments& m, const int e_col[3], const int l_col[5], const Mat3& R_tool,
                  MomentRowsKernel rows_kernel, GramSums& sums) {
  const Vec3 ez = R_tool.col(2);
  GramSums::Scratch& scratch = sums.scratch();
  AffineColumn* const columns = scratch.columns.data();
  const std::size_t k = scratch.count;
  // P = L M = hat(a) [U mu] + w [mu^T m33] (U = sum s^2 u u^T, mu = sum s^2 u, m33 = sum s^2):
  // hat_dual(P) = (tr(U) I - U) a + mu x w (U symmetric) and P.col(3) = a x mu + m33 w.
  const Mat3 U = m.M.topLeftCorner<3, 3>();
  const Mat3 N = U.trace() * Mat3::Identity() - U;
  const Vec3 mu = m.M.col(3).head<3>();
  const double m33 = m.M(3, 3);
  for (std::size_t ci = 0; ci < k; ++ci) {
    AffineColumn& c = columns[ci];
    c.v = mu.cross(c.w);
    c.p3 = m33 * c.w;
    if (c.rotation) {
      c.v.noalias() += N * c.a;
      c.p3 += c.a.cross(mu);
    }
  }
  std::vector<int>& g = scratch.g;
  std::vector<double>& soa = scratch.soa;
  g.clear();
  for (std::size_t ci = 0; ci < k; ++ci) g.push_back(columns[ci].g);
  for (int e = 0; e < 3; ++e) g.push_back(m.edm ? e_col[e] : -1);
  for (int l = 0; l < 5; ++l) g.push_back(m.pixel ? l_col[l] : -1);
  g.push_back(sums.width() - 1);
  const std::size_t K = g.size(), r = K - 1;
  double* const S = sums.sums(g);
  // (a_d, w_d) by component, so that a row's products run as one vector loop; zeros up to the
  // stride, a multiple of 4.
  const std::size_t stride = (k + 3) & ~std::size_t{3};
  soa.assign(kMomentComponents * stride, 0.0);
  double* const aw = soa.data();
  for (std::size_t d = 0; d < k; ++d)
    for (int i = 0; i < 3; ++i) {
      aw[i * stride + d] = columns[d].a(i);
      aw[(3 + i) * stride + d] = columns[d].w(i);
    }
  // Every row's products with the affine columns: row t's x, its count, where it starts.
  std::vector<double>& xs = scratch.x;
  std::vector<std::size_t>& counts = scratch.row_count;
  std::vector<double*>& rows = scratch.row;
  xs.clear();
  counts.clear();
  rows.clear();
  const auto add_row = [&](const Vec3& x_a, const Vec3& x_w, std::size_t count, std::size_t row) {
    xs.insert(xs.end(), {x_a(0), x_a(1), x_a(2), x_w(0), x_w(1), x_w(2)});
    counts.push_back(count);
    rows.push_back(S + row * K);
  };
  for (std::size_t ci = 0; ci < k; ++ci) {
    const AffineColumn& c = columns[ci];
    add_row(c.v, c.p3, ci, ci);
    // A sum of squares: a column that vanishes (a roll about the ray of an EDM's points) must
    // not come out below zero by rounding.
    S[ci * K + ci] += std::max(0.0, c.a.dot(c.v) + c.w.dot(c.p3));
  }
  if (m.edm) {  // the EDM's columns s f_e z_tool: ez . (a x m + w m_3) = a . (m x ez) + w . ez m_3
    const double ez2 = ez.squaredNorm();
    for (std::size_t e = 0; e < 3; ++e) {
      if (e_col[e] < 0) continue;
      const std::size_t row = k + kEdmSlot + e;
      const Eigen::Vector4d mq = m.edm_q.col(e);
      add_row(mq.head<3>().cross(ez), mq(3) * ez, k, row);
      for (std::size_t e2 = 0; e2 <= e; ++e2) S[row * K + k + kEdmSlot + e2] += m.edm_edm(e, e2) * ez2;
      S[r * K + row] += ez.dot(m.edm_r.col(e));
    }
  }
  if (m.pixel) {  // the lens's columns s g_l
    for (std::size_t l = 0; l < 5; ++l) {
      if (l_col[l] < 0) continue;
      const std::size_t row = k + kLensSlot + l;
      // hat_dual of sum s^2 g_l q^T, and sum s^2 g_l
      add_row(R_tool * m.lens_cross.col(l), R_tool * m.lens_sum.col(l), k, row);
      for (std::size_t l2 = 0; l2 <= l; ++l2) S[row * K + k + kLensSlot + l2] += m.lens_lens(l, l2);
      S[r * K + row] += m.lens_r(l);
    }
  }
  add_row(hat_dual(m.R), m.R.col(3), k, r);
  rows_kernel(aw, stride, xs.data(), counts.data(), rows.data(), rows.size());
  S[r * K + r] += m.rr;
}

}  // namespace

bool PositionCost::AddGram(double const* const* parameters, const int* const* column, GramSums& sums) const {
  const int J = static_cast<int>(block_.controls.size());
  const RotationChart identity_chart;
  PositionChain chain;
  if (!true_controls(block_, index_, parameters, &chain)) return false;
  rotation_and_generator(block_.rotations, block_.rotations == Rotations::kManifold ? block_.base_chart : identity_chart,
                         parameters[0], &chain.R_base, &chain.G_base);
  chain.t_base = Eigen::Map<const Vec3>(parameters[1]);
  forward_pass(parameters, J, &chain);
  const MomentRowsKernel rows_kernel = selected_moment_rows();

  for (int tool = 0; tool < block_.num_tools; ++tool) {
    const ToolFrame frame = tool_frame(block_, chain, parameters, J, tool, true);
    ToolMoments m;
    if (!tool_moments(block_, index_, parameters, frame, tool, &m)) return false;
    affine_columns(block_, index_, parameter_block_sizes(), chain, frame, column, &sums.scratch());
    const int e_col[3] = {gram_column(column, index_.edm_scale, 0), gram_column(column, index_.edm_cyclic, 0),
                          gram_column(column, index_.edm_cyclic, 1)};
    int l_col[5];
    for (int l = 0; l < 5; ++l)
      l_col[l] = l < 3 ? gram_column(column, index_.radial[tool], l) : gram_column(column, index_.tangential[tool], l - 3);
    add_products(m, e_col, l_col, frame.R_world, rows_kernel, sums);
  }
  return true;
}

bool PositionCost::AddGram(double const* const* parameters, const int* const* column, int width, double* G) const {
  GramSums sums(width, G);
  return AddGram(parameters, column, sums);
}

GramSums::GramSums(int width, double* G) : width_(width), G_(G), scratch_(std::make_unique<Scratch>()) {}

GramSums::~GramSums() { flush(); }

double* GramSums::sums(const std::vector<int>& g) {
  if (last_ < columns_.size() && columns_[last_].g == g) return columns_[last_].sums.data();
  for (last_ = 0; last_ < columns_.size(); ++last_)
    if (columns_[last_].g == g) return columns_[last_].sums.data();
  columns_.push_back({g, std::vector<double>(g.size() * g.size(), 0.0)});
  return columns_.back().sums.data();
}

void GramSums::flush() {
  for (Columns& c : columns_) {
    const std::size_t K = c.g.size();
    for (std::size_t i = 0; i < K; ++i) {
      if (c.g[i] < 0) continue;
      for (std::size_t j = 0; j <= i; ++j)
        if (c.g[j] >= 0) add_lower(G_, width_, c.g[i], c.g[j], c.sums[i * K + j]);
    }
    std::fill(c.sums.begin(), c.sums.end(), 0.0);
  }
}

}  // namespace rtsceres
