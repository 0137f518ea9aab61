#include "refinement/normal_equations.hpp"

#include <algorithm>
#include <cmath>
#include <string>
#include <utility>

#include <Eigen/Cholesky>

#include "refinement/gram_update.hpp"
#include "rtsceres/errors.hpp"

namespace rtsceres {
namespace {

using RowMajor = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;

// Rows per rank update of the Gram matrix: 32 rows of ~36 columns (9 KB) and the Gram matrix
// (10 KB) stay in L1 while the rows are written and read back (256 rows, in L2, took 30% longer).
constexpr int kBatchRows = 32;

/// Consecutive Gram columns [column, column + length) of a member from consecutive entries of
/// one of its row-major Jacobian blocks: row r's are source[r * stride + t], t < length.
struct Copy {
  const double* source;
  int stride;
  int column;
  int length;
};

/// Per-call buffers of one member's evaluation (Ceres may evaluate groups from several threads).
struct MemberScratch {
  std::vector<Copy> copies;
  std::vector<std::vector<double>> jacobian;
  std::vector<double*> jacobian_ptr;
  std::vector<const double*> parameter;
  std::vector<double> residual;
  std::vector<double> rows;  // the member's stacked rows [J r], row-major
};

/// Evaluates `m` at the slots' parameters, with the Jacobians of the slots that have a Gram column.
bool evaluate_member(const GramLayout& layout, const GramMember& m, double const* const* parameters,
                     MemberScratch& s) {
  const int rows = m.cost->num_residuals();
  const std::size_t k_blocks = m.slots.size();
  s.parameter.resize(k_blocks);
  s.jacobian.resize(k_blocks);
  s.jacobian_ptr.assign(k_blocks, nullptr);
  for (std::size_t k = 0; k < k_blocks; ++k) {
    const int slot = m.slots[k];
    s.parameter[k] = parameters[slot];
    const std::vector<int>& column = layout.column[slot];
    if (std::none_of(column.begin(), column.end(), [](int c) { return c >= 0; })) continue;
    s.jacobian[k].resize(static_cast<std::size_t>(rows) * layout.sizes[slot]);
    s.jacobian_ptr[k] = s.jacobian[k].data();
  }
  s.residual.resize(rows);
  return m.cost->Evaluate(s.parameter.data(), s.residual.data(), s.jacobian_ptr.data());
}

double squared_norm(const std::vector<double>& v) {
  double sum = 0.0;
  for (double x : v) sum += x * x;
  return sum;
}

}  // namespace

bool stack_rows(const GramLayout& layout, const std::vector<GramMember>& members, double const* const* parameters,
                const ceres::LossFunction* loss, int batch_rows,
                const std::function<void(const double* rows, int count)>& consume) {
  const int n = layout.columns;
  RowMajor batch(batch_rows, n + 1);
  int filled = 0;
  MemberScratch s;
  for (const GramMember& member : members) {
    if (!evaluate_member(layout, member, parameters, s)) return false;
    double scale = 1.0;
    if (loss) {
      double rho[3];
      loss->Evaluate(squared_norm(s.residual), rho);
      scale = std::sqrt(std::max(0.0, rho[1]));
    }
    // Where each Gram column of this member comes from: block k's row-major entry i.
    s.copies.clear();
    int covered = 0;
    for (std::size_t k = 0; k < member.slots.size(); ++k) {
      if (!s.jacobian_ptr[k]) continue;
      const int slot = member.slots[k];
      const std::vector<int>& column = layout.column[slot];
      for (int i = 0; i < layout.sizes[slot]; ++i) {
        const int c = column[i];
        if (c < 0) continue;
        ++covered;
        if (i > 0 && !s.copies.empty() && column[i - 1] == c - 1 && s.copies.back().column + s.copies.back().length == c)
          ++s.copies.back().length;
        else
          s.copies.push_back({s.jacobian_ptr[k] + i, layout.sizes[slot], c, 1});
      }
    }
    // The member's rows [J r], column block by column block (a few long loops of fixed length
    // instead of one short copy per block and row), then whole rows into the batch.
    const int rows = member.cost->num_residuals();
    const int width = n + 1;
    s.rows.resize(static_cast<std::size_t>(rows) * width);
    double* M = s.rows.data();
    if (covered < n) std::fill(M, M + static_cast<std::size_t>(rows) * width, 0.0);  // columns it does not see
    for (const Copy& copy : s.copies) {
      const double* src = copy.source;
      double* dst = M + copy.column;
      switch (copy.length) {
        case 1:
          for (int r = 0; r < rows; ++r) dst[r * width] = scale * src[r * copy.stride];
          break;
        case 2:
          for (int r = 0; r < rows; ++r) {
            dst[r * width] = scale * src[r * copy.stride];
            dst[r * width + 1] = scale * src[r * copy.stride + 1];
          }
          break;
        case 3:
          for (int r = 0; r < rows; ++r) {
            dst[r * width] = scale * src[r * copy.stride];
            dst[r * width + 1] = scale * src[r * copy.stride + 1];
            dst[r * width + 2] = scale * src[r * copy.stride + 2];
          }
          break;
        default:
          for (int r = 0; r < rows; ++r)
            for (int t = 0; t < copy.length; ++t) dst[r * width + t] = scale * src[r * copy.stride + t];
      }
    }
    for (int r = 0; r < rows; ++r) M[r * width + n] = scale * s.residual[r];
    int r = 0;
    if (filled == 0)  // whole batches straight from the member's rows, no copy
      for (; rows - r >= batch_rows; r += batch_rows) consume(M + static_cast<std::size_t>(r) * width, batch_rows);
    for (; r < rows; ++r) {
      std::copy(M + r * width, M + (r + 1) * width, batch.row(filled).data());
      if (++filled == batch_rows) {
        consume(batch.data(), filled);
        filled = 0;
      }
    }
  }
  if (filled > 0) consume(batch.data(), filled);
  return true;
}

bool accumulate_normal_equations(const GramLayout& layout, const std::vector<GramMember>& members,
                                 double const* const* parameters, const ceres::LossFunction* loss,
                                 NormalEquations* out) {
  const int n = layout.columns;
  // The lower triangle of [J r]^T [J r] (row-major), one batch of rows at a time.
  const std::size_t m = static_cast<std::size_t>(n) + 1;
  std::vector<double> G(m * m, 0.0);
  const detail::GramUpdateKernel update = detail::selected_gram_update();
  const bool ok = stack_rows(layout, members, parameters, loss, kBatchRows, [&](const double* rows, int count) {
    update(rows, static_cast<std::size_t>(count), m, G.data());
  });
  if (!ok) return false;
  out->A.resize(n, n);
  for (int i = 0; i < n; ++i)
    for (int j = 0; j <= i; ++j) out->A(i, j) = out->A(j, i) = G[i * m + j];
  out->b.resize(n);
  for (int j = 0; j < n; ++j) out->b(j) = G[n * m + j];
  out->c = G[n * m + n];
  return true;
}

void normal_equations_root(const NormalEquations& ne, Eigen::MatrixXd* U, Eigen::VectorXd* w) {
  const int n = static_cast<int>(ne.A.rows());
  U->setZero(n + 1, n);
  w->setZero(n + 1);
  double reached = 0.0;  // b^T A^+ b: the cost the linear model can remove
  if (n > 0) {
    // Unit columns first (A_s = N^-1 A N^-1, N the column norms), so that the pivot test compares
    // directions, not units: metres, radians and ppm columns differ by orders of magnitude.
    const Eigen::VectorXd norm = ne.A.diagonal().cwiseSqrt();
    const Eigen::VectorXd inverse = norm.unaryExpr([](double x) { return x > 0.0 ? 1.0 / x : 0.0; });  // 0: a zero column
    const Eigen::LDLT<Eigen::MatrixXd> ldlt(inverse.asDiagonal() * ne.A * inverse.asDiagonal());
    const Eigen::VectorXd d = ldlt.vectorD();
    const double largest = d.maxCoeff();
    const Eigen::MatrixXd P = ldlt.transpositionsP() * Eigen::MatrixXd::Identity(n, n);
    const Eigen::MatrixXd LtPN = Eigen::MatrixXd(ldlt.matrixU()) * P * norm.asDiagonal();
    Eigen::VectorXd y = P * (inverse.asDiagonal() * ne.b);
    ldlt.matrixL().solveInPlace(y);
    for (int i = 0; i < n; ++i) {
      if (!(largest > 0.0 && d(i) > kRootPivotTolerance * largest)) continue;  // a zero row
      const double root = std::sqrt(d(i));
      U->row(i) = root * LtPN.row(i);
      (*w)(i) = y(i) / root;
      reached += (*w)(i) * (*w)(i);
    }
  }
  // c >= b^T A^+ b exactly; a negative difference is rounding of a model that reaches c.
  (*w)(n) = std::sqrt(std::max(0.0, ne.c - reached));
}

NormalEquationsCost::NormalEquationsCost(GramLayout layout, std::vector<GramMember> members)
    : layout_(std::move(layout)), members_(std::move(members)) {
  require(layout_.column.size() == layout_.sizes.size(), "a Gram layout needs one column map per parameter block");
  for (std::size_t k = 0; k < layout_.sizes.size(); ++k)
    require(static_cast<int>(layout_.column[k].size()) == layout_.sizes[k],
            "a Gram layout's column map must cover every component of its block");
  for (const GramMember& m : members_) {
    require(m.cost != nullptr, "a Gram member needs a cost function");
    const std::vector<int32_t>& sizes = m.cost->parameter_block_sizes();
    require(sizes.size() == m.slots.size(), "a Gram member needs one slot per parameter block");
    for (std::size_t k = 0; k < sizes.size(); ++k)
      if (!(m.slots[k] >= 0 && m.slots[k] < static_cast<int>(layout_.sizes.size()) &&
            sizes[k] == layout_.sizes[m.slots[k]]))  // the message only when needed: this runs per position
        require(false, "a Gram member's parameter block " + std::to_string(k) + " does not match its slot");
  }
  set_num_residuals(layout_.columns + 1);
  *mutable_parameter_block_sizes() = layout_.sizes;
}

std::vector<double> NormalEquationsCost::values(double const* const* parameters) const {
  std::vector<double> v;
  for (std::size_t k = 0; k < layout_.sizes.size(); ++k) v.insert(v.end(), parameters[k], parameters[k] + layout_.sizes[k]);
  return v;
}

bool NormalEquationsCost::normal_equations_at(double const* const* parameters, NormalEquations* out) const {
  std::vector<double> key = values(parameters);
  {
    const std::lock_guard<std::mutex> lock(mutex_);
    if (cached_ && key == cached_key_) {
      *out = cached_normal_equations_;
      return true;
    }
  }
  if (!accumulate_normal_equations(layout_, members_, parameters, nullptr, out)) return false;
  const std::lock_guard<std::mutex> lock(mutex_);
  cached_key_ = std::move(key);
  cached_normal_equations_ = *out;
  cached_ = true;
  return true;
}

bool NormalEquationsCost::cached(double const* const* parameters, NormalEquations* out) const {
  const std::vector<double> key = values(parameters);
  const std::lock_guard<std::mutex> lock(mutex_);
  if (!cached_ || key != cached_key_) return false;
  *out = cached_normal_equations_;
  return true;
}

void NormalEquationsCost::seed(double const* const* parameters, const NormalEquations& ne) {
  require(ne.A.rows() == layout_.columns && ne.A.cols() == layout_.columns && ne.b.size() == layout_.columns,
          "seeded normal equations must have the layout's columns");
  std::vector<double> key = values(parameters);
  const std::lock_guard<std::mutex> lock(mutex_);
  cached_key_ = std::move(key);
  cached_normal_equations_ = ne;
  cached_ = true;
}

bool NormalEquationsCost::Evaluate(double const* const* parameters, double* residuals, double** jacobians) const {
  const int m = layout_.columns + 1;
  // The cost of a candidate step is followed by its Jacobian when the step is accepted, as
  // nearly every step of these fits is: a cost-only call computes the normal equations too,
  // and the call for the Jacobian at the same parameters reuses them.
  NormalEquations ne;
  if (!normal_equations_at(parameters, &ne)) return false;
  if (!jacobians) {
    std::fill(residuals, residuals + m, 0.0);
    residuals[0] = std::sqrt(ne.c);  // the cost alone: any residual vector of that norm
    return true;
  }
  Eigen::MatrixXd U;
  Eigen::VectorXd w;
  normal_equations_root(ne, &U, &w);
  Eigen::Map<Eigen::VectorXd>(residuals, m) = w;
  for (std::size_t k = 0; k < layout_.sizes.size(); ++k) {
    if (!jacobians[k]) continue;
    const int size = layout_.sizes[k];
    Eigen::Map<RowMajor> jac(jacobians[k], m, size);
    for (int i = 0; i < size; ++i) {
      const int c = layout_.column[k][i];
      if (c >= 0)
        jac.col(i) = U.col(c);
      else
        jac.col(i).setZero();
    }
  }
  return true;
}

}  // namespace rtsceres
