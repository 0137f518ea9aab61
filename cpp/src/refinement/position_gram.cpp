// PositionCost::AddGram: the normal equations of a refinement position's rows from the moments
// of its points, without forming the rows (optimize_cost.hpp).
#include <algorithm>
#include <array>
#include <cstddef>
#include <vector>

#include <Eigen/Geometry>

#include "refinement/optimize_cost.hpp"
#include "refinement/position_chain.hpp"
#include "sensors/sensor_terms.hpp"

namespace rtsceres {

using namespace detail;

namespace {

using Mat34 = Eigen::Matrix<double, 3, 4>;

/// For X (3 x 4), v with <X.leftCols<3>(), hat(a)> = a . v (Frobenius product): the products of
/// a rotation column's a x u part with anything reduce to a dot product with v.
Vec3 hat_dual(const Mat34& X) { return Vec3(X(2, 1) - X(1, 2), X(0, 2) - X(2, 0), X(1, 0) - X(0, 1)); }

/// A Gram column that is affine in u (a point from its tool's origin): the rows of a point of
/// weight s are s (a x u + w) (`rotation`) or s w, i.e. s L q with L = [hat(a) w], q = (u, 1).
struct AffineColumn {
  int g;
  bool rotation;  // else a = 0
  Vec3 a, w;
  Vec3 v, p3;  // of P = L M (M the moments of q): hat_dual(P) and P.col(3)
};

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
  // Pixels: the rows of lens column l are s g_l, g_l = R_tool d local / d lens_l.
  bool pixel = false;
  std::array<Mat34, 5> lens_q;                                               // sum s^2 g_l q^T
  Eigen::Matrix<double, 5, 5> lens_lens = Eigen::Matrix<double, 5, 5>::Zero();  // sum s^2 g_l . g_l'
  Eigen::Matrix<double, 5, 1> lens_r = Eigen::Matrix<double, 5, 1>::Zero();     // sum s g_l . r
  ToolMoments() {
    for (Mat34& X : lens_q) X.setZero();
  }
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
    if (!reading_point(block, index, parameters, pt, true, &reading)) return false;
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
    } else if (pt.source == PointSource::kPixel) {
      m->pixel = true;
      const Eigen::Matrix<double, 3, 5> g = frame.R_world * reading.d_local_lens;
      for (int l = 0; l < 5; ++l) m->lens_q[l].noalias() += (s2 * g.col(l)) * q.transpose();
      m->lens_lens.noalias() += s2 * (g.transpose() * g);
      m->lens_r.noalias() += s * (g.transpose() * r);
    }
  }
  return true;
}

/// The columns affine in u of a tool's points, as chain_rows and tool_rows write them (p - o =
/// u + (t_world - o)): the base, the joints, the encoder terms, the tool.
void affine_columns(const PositionBlock& block, const SensorBlockIndex& index, const std::vector<int32_t>& sizes,
                    const PositionChain& chain, const ToolFrame& frame, const int* const* column,
                    std::vector<AffineColumn>* columns) {
  const int J = static_cast<int>(block.controls.size());
  const Vec3 origin = frame.t_world;
  columns->clear();
  const auto rotation = [&](int b, int i, const Vec3& a, const Vec3& w) {
    if (const int g = gram_column(column, b, i); g >= 0) columns->push_back({g, true, a, w, Vec3::Zero(), Vec3::Zero()});
  };
  const auto translation = [&](int b, int i, const Vec3& w) {
    if (const int g = gram_column(column, b, i); g >= 0)
      columns->push_back({g, false, Vec3::Zero(), w, Vec3::Zero(), Vec3::Zero()});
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

/// The products of the affine columns with each other and with r, and r's with itself.
void add_affine_products(const ToolMoments& m, std::vector<AffineColumn>& columns, int width, double* G) {
  const int r_col = width - 1;
  // <L_d, L_c M> = a_d . hat_dual(L_c M) + w_d . (L_c M).col(3).
  for (AffineColumn& c : columns) {
    Mat34 P;
    for (int j = 0; j < 4; ++j) {
      P.col(j) = c.w * m.M(3, j);
      if (c.rotation) P.col(j) += c.a.cross(m.M.col(j).head<3>());
    }
    c.v = hat_dual(P);
    c.p3 = P.col(3);
  }
  // The pairs as dot products of (a_d, w_d) with (v_c, p3_c), the (a_d, w_d) stored by
  // component so that the products for every d run as one vector loop. Per thread (Ceres may
  // evaluate from several), kept from call to call.
  thread_local std::vector<double> soa;
  const std::size_t k = columns.size();
  soa.resize(7 * k);
  double* const aw = soa.data();   // 6 x k: a_d then w_d, by component
  double* const dot = aw + 6 * k;  // the products of column c
  for (std::size_t d = 0; d < k; ++d)
    for (int i = 0; i < 3; ++i) {
      aw[i * k + d] = columns[d].a(i);
      aw[(3 + i) * k + d] = columns[d].w(i);
    }
  const Vec3 r_v = hat_dual(m.R);
  const Vec3 r_3 = m.R.col(3);
  for (std::size_t ci = 0; ci < k; ++ci) {
    const AffineColumn& c = columns[ci];
    const double x[6] = {c.v(0), c.v(1), c.v(2), c.p3(0), c.p3(1), c.p3(2)};
    for (std::size_t d = 0; d <= ci; ++d)
      dot[d] = aw[d] * x[0] + aw[k + d] * x[1] + aw[2 * k + d] * x[2] + aw[3 * k + d] * x[3] + aw[4 * k + d] * x[4] +
               aw[5 * k + d] * x[5];
    for (std::size_t d = 0; d < ci; ++d) add_lower(G, width, c.g, columns[d].g, dot[d]);
    // A sum of squares: a column that vanishes (a roll about the ray of an EDM's points) must
    // not come out below zero by rounding.
    add_lower(G, width, c.g, c.g, std::max(0.0, dot[ci]));
    add_lower(G, width, r_col, c.g, c.a.dot(r_v) + c.w.dot(r_3));
  }
  G[static_cast<std::size_t>(r_col) * width + r_col] += m.rr;
}

/// The products of the EDM's columns (s f_e z_tool) with the affine ones, each other and r.
void add_edm_products(const ToolMoments& m, const std::vector<AffineColumn>& columns, const Vec3& ez, const int e_col[3],
                      int width, double* G) {
  const int r_col = width - 1;
  const double ez2 = ez.squaredNorm();
  for (int e = 0; e < 3; ++e) {
    if (e_col[e] < 0) continue;
    const Eigen::Vector4d mq = m.edm_q.col(e);
    // ez . (a x m + w m_3) = a . (m x ez) + w . ez m_3.
    const Vec3 y_a = mq.head<3>().cross(ez), y_w = mq(3) * ez;
    for (const AffineColumn& c : columns) add_lower(G, width, e_col[e], c.g, c.a.dot(y_a) + c.w.dot(y_w));
    for (int e2 = 0; e2 <= e; ++e2)
      if (e_col[e2] >= 0) add_lower(G, width, e_col[e], e_col[e2], m.edm_edm(e, e2) * ez2);
    add_lower(G, width, r_col, e_col[e], ez.dot(m.edm_r.col(e)));
  }
}

/// The products of the lens's columns (s g_l) with the affine ones, each other and r.
void add_lens_products(const ToolMoments& m, const std::vector<AffineColumn>& columns, const int l_col[5], int width,
                       double* G) {
  const int r_col = width - 1;
  for (int l = 0; l < 5; ++l) {
    if (l_col[l] < 0) continue;
    const Vec3 v = hat_dual(m.lens_q[l]);
    const Vec3 p3 = m.lens_q[l].col(3);
    for (const AffineColumn& c : columns) add_lower(G, width, l_col[l], c.g, c.a.dot(v) + c.w.dot(p3));
    for (int l2 = 0; l2 <= l; ++l2)
      if (l_col[l2] >= 0) add_lower(G, width, l_col[l], l_col[l2], m.lens_lens(l, l2));
    add_lower(G, width, r_col, l_col[l], m.lens_r(l));
  }
}

}  // namespace

bool PositionCost::AddGram(double const* const* parameters, const int* const* column, int width, double* G) const {
  const int J = static_cast<int>(block_.controls.size());
  const RotationChart identity_chart;
  PositionChain chain;
  if (!true_controls(block_, index_, parameters, &chain)) return false;
  rotation_and_generator(block_.rotations, block_.rotations == Rotations::kManifold ? block_.base_chart : identity_chart,
                         parameters[0], &chain.R_base, &chain.G_base);
  chain.t_base = Eigen::Map<const Vec3>(parameters[1]);
  forward_pass(parameters, J, &chain);

  thread_local std::vector<AffineColumn> columns;  // per thread, kept from call to call
  for (int tool = 0; tool < block_.num_tools; ++tool) {
    const ToolFrame frame = tool_frame(block_, chain, parameters, J, tool, true);
    ToolMoments m;
    if (!tool_moments(block_, index_, parameters, frame, tool, &m)) return false;
    affine_columns(block_, index_, parameter_block_sizes(), chain, frame, column, &columns);
    add_affine_products(m, columns, width, G);
    if (m.edm) {
      const int e_col[3] = {gram_column(column, index_.edm_scale, 0), gram_column(column, index_.edm_cyclic, 0),
                            gram_column(column, index_.edm_cyclic, 1)};
      add_edm_products(m, columns, frame.R_world.col(2), e_col, width, G);
    }
    if (m.pixel) {
      int l_col[5];
      for (int l = 0; l < 5; ++l)
        l_col[l] = l < 3 ? gram_column(column, index_.radial[tool], l) : gram_column(column, index_.tangential[tool], l - 3);
      add_lens_products(m, columns, l_col, width, G);
    }
  }
  return true;
}

}  // namespace rtsceres
