#include "refinement/normal_equations.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <string>
#include <stdexcept>
#include <utility>

#include <Eigen/Cholesky>

#include "refinement/gram_update.hpp"
#include "refinement/optimize_cost.hpp"
#include "rtsceres/errors.hpp"

namespace rtsceres {
namespace {

/// require() with a literal message: the checks run per position and point, and a std::string
/// argument would be built (and allocated) on every call, not only when one fails.
void require(bool condition, const char* message) {
  if (!condition) throw std::invalid_argument(message);
}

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
  int block;  // the member's parameter block it comes from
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

namespace {

/// Evaluates member `member` at `parameters` and lists in s.copies where each of its Gram
/// columns comes from (block k's row-major entry i); its rows' scale, sqrt(rho') with `loss`
/// (else 1), in *scale and the number of columns it sees in *covered. False if the evaluation
/// fails.
bool member_copies(const GramLayout& layout, const GramMember& member, double const* const* parameters,
                   const ceres::LossFunction* loss, MemberScratch& s, double* scale, int* covered) {
  if (!evaluate_member(layout, member, parameters, s)) return false;
  *scale = 1.0;
  if (loss) {
    double rho[3];
    loss->Evaluate(squared_norm(s.residual), rho);
    *scale = std::sqrt(std::max(0.0, rho[1]));
  }
  s.copies.clear();
  *covered = 0;
  for (std::size_t k = 0; k < member.slots.size(); ++k) {
    if (!s.jacobian_ptr[k]) continue;
    const int slot = member.slots[k];
    const std::vector<int>& column = layout.column[slot];
    for (int i = 0; i < layout.sizes[slot]; ++i) {
      const int c = column[i];
      if (c < 0) continue;
      ++*covered;
      if (i > 0 && !s.copies.empty() && column[i - 1] == c - 1 && s.copies.back().column + s.copies.back().length == c)
        ++s.copies.back().length;
      else
        s.copies.push_back({s.jacobian_ptr[k] + i, layout.sizes[slot], c, 1, static_cast<int>(k)});
    }
  }
  return true;
}

/// Member `member`'s stacked rows [J r] at `parameters` into s.rows (row-major, rows x
/// (layout.columns + 1)), scaled by sqrt(rho') with `loss`; its number of rows, or -1 if its
/// evaluation fails.
int member_rows(const GramLayout& layout, const GramMember& member, double const* const* parameters,
                const ceres::LossFunction* loss, MemberScratch& s) {
  const int n = layout.columns;
  double scale;
  int covered;
  if (!member_copies(layout, member, parameters, loss, s, &scale, &covered)) return -1;
  // The member's rows [J r], column block by column block (a few long loops of fixed length
  // instead of one short copy per block and row).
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
  return rows;
}

/// Column patterns a Gram accumulation keeps apart before it takes the rows whole: an RTS's
/// position has two (the camera's points do not see the EDM's blocks and the EDM's points not
/// the camera's), a few more leave room for others.
constexpr std::size_t kMaxPatterns = 8;

/// The Gram matrix of rows [J r] that leaves out, point by point, the Jacobian blocks its rows
/// do not see (PositionCost::point_sees): a point sees only its own tool's and sensor's blocks
/// (for an RTS's camera or EDM point, a third of the columns), and the products of a zero block
/// add nothing. The points of one column pattern share a batch of rows and a Gram matrix of
/// their own columns, added into the whole at the end: the same sums, in another order. Other
/// cost functions' rows are taken whole.
class PatternGram {
 public:
  PatternGram(int n, detail::GramUpdateKernel update) : n_(n), words_((n + 63) / 64), update_(update) {}

  /// Adds the rows of `member` (member_copies: s.copies, s.residual, `scale`).
  void add(const GramMember& member, const MemberScratch& s, double scale) {
    const int rows = member.cost->num_residuals();
    const auto* position = dynamic_cast<const PositionCost*>(member.cost);
    // The keys hold for the next member with the same copies (the positions of a grid share them).
    bool same = s.copies.size() == signature_.size() && (position != nullptr) == keyed_positions_;
    for (std::size_t k = 0; same && k < s.copies.size(); ++k) {
      const Copy& c = s.copies[k];
      same = signature_[k] == std::array<int, 4>{c.column, c.length, c.block, c.stride};
    }
    if (!same) {
      keys_.clear();
      signature_.clear();
      for (const Copy& c : s.copies) signature_.push_back({c.column, c.length, c.block, c.stride});
      keyed_positions_ = position != nullptr;
    }
    if (!position) {
      run(s, key(s, nullptr, -1), 0, rows, scale);
      return;
    }
    const std::vector<PointObservation>& points = position->block().points;
    const int n_points = static_cast<int>(points.size());
    for (int j = 0; j < n_points;) {
      // A run of points of the same tool and source: the same blocks.
      int end = j + 1;
      while (end < n_points && points[end].tool == points[j].tool && points[end].source == points[j].source) ++end;
      run(s, key(s, position, j), 3 * j, 3 * end, scale);
      j = end;
    }
  }

  /// The lower triangle of [J r]^T [J r] (row-major (n + 1) x (n + 1)) added to G.
  void finish(double* G) {
    const std::size_t width = static_cast<std::size_t>(n_) + 1;
    for (Pattern& p : patterns_) {
      flush(p);
      const std::size_t m = p.columns.size();
      for (std::size_t i = 0; i < m; ++i)
        for (std::size_t j = 0; j <= i; ++j) G[p.columns[i] * width + p.columns[j]] += p.gram[i * m + j];
    }
  }

 private:
  /// The copies a kind of point (tool, source) takes, into the places of its pattern.
  struct Key {
    int tool = -1;
    PointSource source = PointSource::kToolPoint;
    std::size_t pattern = 0;
    std::vector<std::pair<std::size_t, int>> copies;  // index into the member's copies, place in the pattern's row
  };

  /// The key of point j of `position` (of every row, without one), made on its first use in
  /// the member.
  const Key& key(const MemberScratch& s, const PositionCost* position, int j) {
    const int tool = position ? position->block().points[j].tool : -1;
    const PointSource source = position ? position->block().points[j].source : PointSource::kToolPoint;
    for (const Key& k : keys_)
      if (k.tool == tool && k.source == source) return k;
    Key k;
    k.tool = tool;
    k.source = source;
    mask_.assign(words_, 0);
    for (const Copy& copy : s.copies) {
      if (position && !position->point_sees(j, copy.block)) continue;
      for (int t = 0; t < copy.length; ++t) {
        const int c = copy.column + t;
        mask_[c >> 6] |= std::uint64_t{1} << (c & 63);
      }
    }
    k.pattern = pattern_of(mask_);
    const Pattern& p = patterns_[k.pattern];
    for (std::size_t c = 0; c < s.copies.size(); ++c)
      if (!position || position->point_sees(j, s.copies[c].block)) k.copies.emplace_back(c, p.index_of[s.copies[c].column]);
    keys_.push_back(std::move(k));
    return keys_.back();
  }

  /// Rows [begin, end) of the member, all of key `k`, into its pattern's batch.
  void run(const MemberScratch& s, const Key& k, int begin, int end, double scale) {
    Pattern& p = patterns_[k.pattern];
    const std::size_t m = p.columns.size();
    for (int r = begin; r < end;) {
      const int count = std::min(end - r, kBatchRows - p.filled);
      double* dst = p.batch.data() + static_cast<std::size_t>(p.filled) * m;
      if (p.full) std::fill(dst, dst + count * m, 0.0);  // columns the rows do not see
      for (const auto& [index, place] : k.copies) {
        const Copy* copy = &s.copies[index];
        const double* src = copy->source + static_cast<std::size_t>(r) * copy->stride;
        const int stride = copy->stride;
        double* d = dst + place;  // consecutive columns have consecutive places
        switch (copy->length) {
          case 1:
            for (int i = 0; i < count; ++i) d[i * m] = scale * src[i * stride];
            break;
          case 2:
            for (int i = 0; i < count; ++i) {
              d[i * m] = scale * src[i * stride];
              d[i * m + 1] = scale * src[i * stride + 1];
            }
            break;
          case 3:
            for (int i = 0; i < count; ++i) {
              d[i * m] = scale * src[i * stride];
              d[i * m + 1] = scale * src[i * stride + 1];
              d[i * m + 2] = scale * src[i * stride + 2];
            }
            break;
          default:
            for (int i = 0; i < count; ++i)
              for (int t = 0; t < copy->length; ++t) d[i * m + t] = scale * src[i * stride + t];
        }
      }
      for (int i = 0; i < count; ++i) dst[i * m + m - 1] = scale * s.residual[r + i];
      p.filled += count;
      if (p.filled == kBatchRows) flush(p);
      r += count;
    }
  }

  struct Pattern {
    std::vector<std::uint64_t> mask;
    bool full = false;          // every column (the patterns beyond kMaxPatterns)
    std::vector<int> columns;   // the columns kept, ascending, r's (n) last
    std::vector<int> index_of;  // per column, its place in `columns` (-1: left out)
    std::vector<double> batch;  // kBatchRows x columns.size(), row-major
    int filled = 0;
    std::vector<double> gram;  // lower triangle in the kept columns
  };

  std::size_t pattern_of(const std::vector<std::uint64_t>& mask) {
    for (std::size_t k = 0; k < patterns_.size(); ++k)
      if (patterns_[k].mask == mask) return k;
    if (full_ >= 0) return static_cast<std::size_t>(full_);
    Pattern p;
    p.mask = mask;
    if (patterns_.size() + 1 == kMaxPatterns) {  // the last one takes every column
      p.full = true;
      full_ = static_cast<int>(patterns_.size());
    }
    p.index_of.assign(n_ + 1, -1);
    for (int c = 0; c < n_; ++c)
      if (p.full || (mask[c >> 6] >> (c & 63) & 1)) {
        p.index_of[c] = static_cast<int>(p.columns.size());
        p.columns.push_back(c);
      }
    p.index_of[n_] = static_cast<int>(p.columns.size());
    p.columns.push_back(n_);
    const std::size_t m = p.columns.size();
    p.batch.resize(kBatchRows * m);
    p.gram.assign(m * m, 0.0);
    patterns_.push_back(std::move(p));
    return patterns_.size() - 1;
  }

  void flush(Pattern& p) {
    if (p.filled == 0) return;
    update_(p.batch.data(), static_cast<std::size_t>(p.filled), p.columns.size(), p.gram.data());
    p.filled = 0;
  }

  const int n_;
  const std::size_t words_;
  const detail::GramUpdateKernel update_;
  std::vector<Pattern> patterns_;
  int full_ = -1;
  std::vector<std::uint64_t> mask_;
  std::vector<Key> keys_;  // of the members with copies `signature_`
  std::vector<std::array<int, 4>> signature_;  // column, length, block and stride of each copy
  bool keyed_positions_ = false;
};

}  // namespace

bool stack_rows(const GramLayout& layout, const std::vector<GramMember>& members, double const* const* parameters,
                const ceres::LossFunction* loss, int batch_rows,
                const std::function<void(const double* rows, int count)>& consume) {
  const int n = layout.columns;
  const int width = n + 1;
  RowMajor batch(batch_rows, width);
  int filled = 0;
  MemberScratch s;
  for (const GramMember& member : members) {
    const int rows = member_rows(layout, member, parameters, loss, s);
    if (rows < 0) return false;
    const double* M = s.rows.data();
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
  // The lower triangle of [J r]^T [J r] (row-major), one batch of rows at a time, each point's
  // rows in the columns they see (PatternGram).
  const std::size_t m = static_cast<std::size_t>(n) + 1;
  std::vector<double> G(m * m, 0.0);
  PatternGram gram(n, detail::selected_gram_update());
  MemberScratch s;
  std::vector<const int*> column;  // a PositionCost member's Gram columns, per block
  GramSums sums(static_cast<int>(m), G.data());  // the PositionCost members'
  for (const GramMember& member : members) {
    // A position's rows without a loss: their products from the moments of its points, without
    // forming them (PositionCost::AddGram).
    if (const auto* position = loss ? nullptr : dynamic_cast<const PositionCost*>(member.cost)) {
      const std::size_t k_blocks = member.slots.size();
      s.parameter.resize(k_blocks);
      column.assign(k_blocks, nullptr);
      for (std::size_t k = 0; k < k_blocks; ++k) {
        const int slot = member.slots[k];
        s.parameter[k] = parameters[slot];
        const std::vector<int>& c = layout.column[slot];
        if (std::any_of(c.begin(), c.end(), [](int x) { return x >= 0; })) column[k] = c.data();
      }
      if (!position->AddGram(s.parameter.data(), column.data(), sums)) return false;
      continue;
    }
    double scale;
    int covered;
    if (!member_copies(layout, member, parameters, loss, s, &scale, &covered)) return false;
    gram.add(member, s, scale);
  }
  gram.finish(G.data());
  sums.flush();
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
    // P as a permutation (U P moves U's columns), not as a dense matrix multiplied in.
    const Eigen::PermutationMatrix<Eigen::Dynamic, Eigen::Dynamic, int> P(ldlt.transpositionsP());
    const Eigen::MatrixXd LtPN = (Eigen::MatrixXd(ldlt.matrixU()) * P) * norm.asDiagonal();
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
