// optimize(): the refinement stage by stage, each stage in a file of its own:
//   optimize_options.cpp       the options checked, and the names of their choices
//   weighting.cpp              the observations checked and weighed, the positions' whitening
//   sensor_plan.cpp            the candidate sensor terms; readings of the others resolved
//   parameter_blocks.cpp       the parameter blocks of eq. 99 and of the sensor terms, and back
//   gauge.cpp                  what the gauge and OptimizeOptions::constant hold, the bounds
//   residual_groups.cpp        the residual blocks, the free parameters, groups by normal equations
//   sensor_identification.cpp  which sensor terms the observations identify
//   covariance.cpp             rank, condition and standard deviations from the Jacobian
// and here the solve.
#include "rtsceres/refinement/optimize.hpp"

#include <chrono>
#include <exception>
#include <functional>
#include <iostream>
#include <limits>
#include <memory>
#include <mutex>
#include <optional>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

#include <Eigen/Core>
#include <ceres/iteration_callback.h>
#include <ceres/loss_function.h>
#include <ceres/problem.h>
#include <ceres/solver.h>
#include <ceres/types.h>
#include <glog/logging.h>

#include "refinement/covariance.hpp"
#include "refinement/gauge.hpp"
#include "refinement/parameter_blocks.hpp"
#include "refinement/residual_groups.hpp"
#include "refinement/sensor_identification.hpp"
#include "refinement/sensor_plan.hpp"
#include "refinement/weighting.hpp"
#include "rtsceres/errors.hpp"

namespace rtsceres {

using namespace refinement;

namespace {

// Levenberg-Marquardt starts nearly as Gauss-Newton: a start from the geometric extraction is
// within millimetres and milliradians, and Ceres's default radius (1e4) damps the small singular
// directions (the camera roll, the gimbal-locked Euler angles) for ~8 iterations while the
// radius grows by at most 3x per step. A failed step shrinks it again.
constexpr double kInitialTrustRegionRadius = 1e10;

/// Ulps of a point's magnitude that a residual at round-off may differ by: the chain of eq. 10
/// composes ~10 rotations and translations, each rounding once, and the measured point itself is
/// rounded (random-walk growth ~sqrt(10) ulp; 8 leaves a margin). The solve stops below it.
constexpr double kRoundOffUlps = 8.0;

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

/// Stops the solve once the cost is at the round-off of the measured points: beyond it Ceres's
/// relative tests see only rounding noise (cost changes of the order of the cost itself, steps
/// of the conditioning times eps) and would shrink the trust region through a dozen rejected
/// steps before they hold.
class RoundOffStop final : public ceres::IterationCallback {
 public:
  explicit RoundOffStop(double floor) : floor_(floor) {}
  ceres::CallbackReturnType operator()(const ceres::IterationSummary& s) override {
    if (!(s.cost <= floor_)) return ceres::SOLVER_CONTINUE;
    reached_ = true;
    return ceres::SOLVER_TERMINATE_SUCCESSFULLY;
  }
  bool reached() const { return reached_; }

 private:
  const double floor_;
  bool reached_ = false;
};

/// The cost of residuals at round-off: each of the 3 components of a point of magnitude |x|
/// (at least 1 m) off by kRoundOffUlps ulp of |x|, times its weight, 1/2 sum of squares. 0 (no
/// test) with position covariances, whose whitened residuals have other units.
double round_off_cost(const std::vector<Observation>& observations, const WeightedObservations& weighted,
                      const OptimizeOptions& options) {
  if (!options.position_covariances.empty()) return 0.0;
  double cost = 0.0;
  for (std::size_t i = 0; i < observations.size(); ++i) {
    const double r = kRoundOffUlps * std::numeric_limits<double>::epsilon() *
                     std::max(1.0, observations[i].measured.norm());
    cost += 0.5 * 3.0 * weighted.weight[i] * r * r;
  }
  return cost;
}

ceres::Solver::Summary solve(ceres::Problem& problem, const OptimizeOptions& options, double round_off,
                             bool* at_round_off) {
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
  RoundOffStop stop(round_off);
  so.callbacks.push_back(&stop);  // after the user's, which sees every iteration first
  ceres::Solver::Summary summary;
  ceres::Solve(so, &problem, &summary);
  if (callback && callback->error()) std::rethrow_exception(callback->error());
  *at_round_off = stop.reached() && summary.termination_type == ceres::USER_SUCCESS;
  if (options.verbose) std::cout << summary.BriefReport() << std::endl;
  return summary;
}

void report_solve(const ceres::Solver::Summary& summary, OptimizeResult& result) {
  result.initial_cost = summary.initial_cost;
  result.final_cost = summary.final_cost;
  result.iterations = static_cast<int>(summary.iterations.size()) - 1;  // iteration 0 is the start
  result.termination = ceres::TerminationTypeToString(summary.termination_type);
  result.message = summary.message;
  result.solve_time_s = summary.total_time_in_seconds;
}

/// What optimize() and residual_jacobian() both solve for: the problem prepared stage by stage
/// (options and observations checked, weighed, the sensor terms planned and the other readings
/// resolved, the parameter blocks with what the gauge and the user hold, the residual blocks
/// and, with sensor terms, which of them the observations identify). Built in place and never
/// moved: the groups' and the problem's pointers go into `pb`'s values.
struct PreparedProblem {
  /// What the set-up is for: a solve also checks the start against the bounds and always
  /// groups the residual blocks by normal equations.
  enum class Purpose { kSolve, kJacobian };

  /// `owned`: the same observations where the caller gives them up (their readings are then
  /// resolved in place), else nullptr (resolved in a copy).
  PreparedProblem(const KinematicModel& start, const std::vector<Observation>& observations,
                  const OptimizeOptions& options, Purpose purpose, std::vector<Observation>* owned = nullptr);
  PreparedProblem(const PreparedProblem&) = delete;
  PreparedProblem& operator=(const PreparedProblem&) = delete;

  WeightedObservations weighted;
  SensorPlan plan;
  std::vector<Observation> resolved;  // the readings the plan does not estimate resolved
  ParameterBlocks pb;
  std::vector<std::string> held;  // by the gauge, the user and the identification
  std::vector<std::vector<std::size_t>> positions;
  std::vector<Eigen::MatrixXd> whitening;
  std::unique_ptr<ceres::LossFunction> loss;
  std::vector<ResidualBlock> residual_blocks;
  std::vector<Group> groups;  // without a robust loss
  std::optional<StartNormalEquations> at_start;  // with sensor terms: the identification's pass
  std::vector<ParameterIdentification> identification;
};

PreparedProblem::PreparedProblem(const KinematicModel& start, const std::vector<Observation>& observations,
                                 const OptimizeOptions& options, Purpose purpose, std::vector<Observation>* owned) {
  init_logging();
  validate_problem(start, observations, options);
  weighted = weigh_observations(start, observations, options);

  // The sensor terms to estimate, and the readings of those held resolved at the start's values.
  plan = plan_sensor_terms(start, observations, weighted, options);
  // Moved from only here, after the last look at the observations as given.
  resolved = owned ? resolve_readings(start, std::move(*owned), weighted, plan)
                   : resolve_readings(start, observations, weighted, plan);

  // The parameters of eq. 99 and the sensor terms, what the gauge and the user hold, the bounds.
  pb = make_parameter_blocks(start, weighted.tools, plan, options);
  if (options.gauge == Gauge::kFixed) held = fix_gauge(pb, resolved, weighted, options.rotations);
  hold_constants(pb, options, weighted.tools, held);
  if (purpose == Purpose::kSolve) require_start_inside_bounds(pb);

  // The residuals: one block per control position, whitened for generalised least squares.
  positions = group_positions(resolved, weighted.weight);
  whitening = whitening_matrices(options, positions);
  loss = make_loss(options);
  residual_blocks =
      make_residual_blocks(pb, {start, plan, resolved, weighted, positions, whitening, loss != nullptr, options});
  const bool sensors = options.sensors != SensorTerms::kNone;
  if (!loss && (purpose == Purpose::kSolve || sensors)) groups = group_residual_blocks(pb, residual_blocks);
  // The identification's pass over the rows at the start, by groups, is the solver's first too.
  if (sensors) {
    const FreeParameters candidates = free_columns(pb);
    at_start = start_normal_equations(groups, pb, candidates, options.num_threads);
    identification = identify_sensor_terms(pb, residual_blocks, loss.get(), options, candidates,
                                           at_start ? std::optional(at_start->A) : std::nullopt, held);
  }
}

}  // namespace

namespace {

/// optimize(); `owned` as for PreparedProblem.
OptimizeResult solve_prepared(const KinematicModel& start, const std::vector<Observation>& observations,
                              const OptimizeOptions& options, std::vector<Observation>* owned) {
  const auto wall_start = std::chrono::steady_clock::now();
  PreparedProblem prepared(start, observations, options, PreparedProblem::Purpose::kSolve, owned);
  ParameterBlocks& pb = prepared.pb;
  const std::vector<Observation>& resolved = prepared.resolved;
  const WeightedObservations& weighted = prepared.weighted;
  const std::vector<std::vector<std::size_t>>& positions = prepared.positions;
  const std::vector<ResidualBlock>& residual_blocks = prepared.residual_blocks;
  ceres::LossFunction* const loss = prepared.loss.get();
  const std::vector<Eigen::MatrixXd>& whitening = prepared.whitening;
  std::vector<Group>& groups = prepared.groups;
  OptimizeResult result;
  result.notes = prepared.plan.notes;
  result.identification = std::move(prepared.identification);
  const FreeParameters free = free_parameters(pb);
  ceres::Problem problem(problem_options());
  add_parameters(problem, pb, free);
  if (loss)
    add_point_blocks(problem, pb, residual_blocks, loss);
  else
    add_groups(problem, pb, free, groups, prepared.at_start);

  bool at_round_off = false;
  const ceres::Solver::Summary summary =
      solve(problem, options, round_off_cost(resolved, weighted, options), &at_round_off);
  report_solve(summary, result);
  if (at_round_off) {
    result.termination = "CONVERGENCE";
    result.message = "the cost reached the round-off of the measured points";
  }
  result.held = prepared.held;
  result.num_parameters = free.count;
  for (const std::vector<std::size_t>& members : positions) result.num_points += static_cast<int>(members.size());
  result.num_residuals = 3 * result.num_points;
  result.num_positions = static_cast<int>(positions.size());
  result.model = refined_model(start, pb, weighted.tools, options.rotations, prepared.plan.cyclic_wavelength);
  result.parameter_names = parameter_names(start, weighted.tools);
  for (std::string& name : sensor_parameter_names(pb)) result.parameter_names.push_back(std::move(name));
  const EulerTable table = euler_table(pb, options.rotations, static_cast<int>(result.parameter_names.size()));
  result.parameters = table.parameters;

  // Diagnostics from one QR of the Jacobian at the solution: J = Q R, R = U S V^T.
  const Eigen::JacobiSVD<Eigen::MatrixXd> svd =
      r_factor_svd(jacobian_r_factor(residual_blocks, pb, free, loss, cached_gram(groups, pb, free)));
  report_singular_values(svd.singularValues(), result);
  const int dof_residual = result.num_residuals - result.num_parameters;
  if (dof_residual > 0) result.variance_factor = 2.0 * summary.final_cost / dof_residual;

  // Standard deviations (fixed gauge): a-priori with position covariances, else scaled by the fit.
  if (const std::string why = why_no_standard_deviations(options, result); !why.empty()) {
    result.notes.push_back(why);
  } else {
    const std::optional<BlockCovariances> covariances =
        options.covariance == CovarianceAlgorithm::kCeres
            ? covariance_from_ceres(pb, free, residual_blocks, loss)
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

}  // namespace

OptimizeResult optimize(const KinematicModel& start, const std::vector<Observation>& observations,
                        const OptimizeOptions& options) {
  return solve_prepared(start, observations, options, nullptr);
}

OptimizeResult optimize(const KinematicModel& start, std::vector<Observation>&& observations,
                        const OptimizeOptions& options) {
  return solve_prepared(start, observations, options, &observations);
}

ResidualJacobian residual_jacobian(const KinematicModel& start, const std::vector<Observation>& observations,
                                   const OptimizeOptions& options, const Eigen::VectorXd* parameters) {
  // optimize()'s set-up; the identification holds what optimize() would hold (at the start, as there).
  PreparedProblem prepared(start, observations, options, PreparedProblem::Purpose::kJacobian);
  ParameterBlocks& pb = prepared.pb;
  const std::vector<std::vector<std::size_t>>& positions = prepared.positions;
  const std::vector<ResidualBlock>& residual_blocks = prepared.residual_blocks;
  const ceres::LossFunction* const loss = prepared.loss.get();
  ResidualJacobian out;
  out.held = prepared.held;
  const FreeParameters free = free_columns(pb);
  if (free.count == 0) throw std::invalid_argument("every parameter is held (gauge and constant); there is no Jacobian");
  if (parameters) {  // before any is written
    require(parameters->size() == free.count, "parameters must hold " + std::to_string(free.count) +
                                                  " values (the free parameters), got " +
                                                  std::to_string(parameters->size()));
    require(parameters->allFinite(), "parameters contain NaN or Inf");
  }
  out.parameters.resize(free.count);
  out.parameter_names.resize(free.count);
  for (std::size_t bi = 0; bi < pb.blocks.size(); ++bi) {
    Block& b = pb.blocks[bi];
    for (int i = 0; i < b.size; ++i) {
      const int c = free.column[bi][i];
      if (c < 0) continue;
      if (parameters) b.values[i] = (*parameters)(c);
      out.parameters(c) = b.values[i];
      // A manifold rotation's coordinates are not Euler angles: name them w1, w2, w3.
      out.parameter_names[c] = b.kind == Kind::kRotation && options.rotations == Rotations::kManifold
                                   ? b.prefix + ".w" + std::to_string(i + 1)
                                   : component_name(b, i);
    }
  }
  // Every residual block with the Jacobians of its blocks that have free components; a block's
  // rows go to its observations' rows.
  const std::size_t n_obs = observations.size();
  out.residuals = Eigen::VectorXd::Zero(3 * static_cast<Eigen::Index>(n_obs));
  out.jacobian = Eigen::MatrixXd::Zero(3 * static_cast<Eigen::Index>(n_obs), free.count);
  using RowMajor = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
  std::size_t next_block = 0;
  for (const std::vector<std::size_t>& members : positions) {
    const std::size_t blocks_here = loss ? members.size() : 1;  // per point with a robust loss
    for (std::size_t k = 0; k < blocks_here; ++k) {
      const ResidualBlock& rb = residual_blocks[next_block++];
      const int rows = rb.cost->num_residuals();
      std::vector<const double*> values;
      std::vector<RowMajor> jac(rb.blocks.size());
      std::vector<double*> jac_ptr(rb.blocks.size(), nullptr);
      for (std::size_t s = 0; s < rb.blocks.size(); ++s) {
        const Block& b = pb.blocks[rb.blocks[s]];
        values.push_back(b.values.data());
        if (b.constant()) continue;
        jac[s].resize(rows, b.size);
        jac_ptr[s] = jac[s].data();
      }
      Eigen::VectorXd r(rows);
      if (!rb.cost->Evaluate(values.data(), r.data(), jac_ptr.data()))
        throw std::invalid_argument("a reading cannot be inverted at these parameters (an encoder, EDM or lens term "
                                    "too large); evaluate nearer the start");
      for (int j = 0; j < rows / 3; ++j) {
        const Eigen::Index row = 3 * static_cast<Eigen::Index>(loss ? members[k] : members[j]);
        out.residuals.segment<3>(row) = r.segment<3>(3 * j);
        for (std::size_t s = 0; s < rb.blocks.size(); ++s) {
          if (!jac_ptr[s]) continue;
          const int bi = rb.blocks[s];
          for (int i = 0; i < pb.blocks[bi].size; ++i)
            if (const int c = free.column[bi][i]; c >= 0) out.jacobian.block<3, 1>(row, c) = jac[s].block<3, 1>(3 * j, i);
        }
      }
    }
  }
  return out;
}

}  // namespace rtsceres
