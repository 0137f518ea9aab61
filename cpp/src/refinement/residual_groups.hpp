// The residuals of the refinement and the Ceres problem they go into: one residual block per
// control position (per point with a robust loss), the free parameters the solver moves, and
// consecutive positions grouped and presented to Ceres by their normal equations
// (normal_equations.hpp).
#pragma once

#include <array>
#include <cstddef>
#include <memory>
#include <optional>
#include <vector>

#include <Eigen/Core>
#include <ceres/cost_function.h>
#include <ceres/loss_function.h>
#include <ceres/manifold.h>
#include <ceres/problem.h>

#include "refinement/normal_equations.hpp"
#include "refinement/parameter_blocks.hpp"
#include "refinement/sensor_plan.hpp"
#include "refinement/weighting.hpp"
#include "rtsceres/kinematics/kinematic_model.hpp"
#include "rtsceres/refinement/optimize.hpp"

namespace rtsceres::refinement {

/// The robust loss of OptimizeOptions::loss (nullptr for none).
std::unique_ptr<ceres::LossFunction> make_loss(const OptimizeOptions& options);

/// A residual block of one position (or one point, with a robust loss): its cost function and
/// the indices into ParameterBlocks::blocks of its parameter blocks.
struct ResidualBlock {
  std::unique_ptr<ceres::CostFunction> cost;
  std::vector<int> blocks;
};

/// Everything add_residual_blocks reads besides the problem it fills.
struct ResidualInputs {
  const KinematicModel& start;
  const SensorPlan& plan;
  const std::vector<Observation>& observations;  // readings resolved (resolve_readings)
  const WeightedObservations& weighted;
  const std::vector<std::vector<std::size_t>>& positions;
  const std::vector<Eigen::MatrixXd>& whitening;
  bool per_point;  // a residual block per point (robust loss), else per position
  const OptimizeOptions& options;
};

/// One residual block per control position, or per point with a robust loss (so one gross point
/// does not discount the others of its position).
std::vector<ResidualBlock> make_residual_blocks(const ParameterBlocks& pb, const ResidualInputs& in);

/// A problem that owns nothing: the residual blocks, the groups and FreeParameters do.
ceres::Problem::Options problem_options();

/// What the solver moves: the held components as constant blocks or subset manifolds, the bounds
/// of the others, and the column of each free component in the Jacobian.
struct FreeParameters {
  std::vector<std::unique_ptr<ceres::Manifold>> manifolds;  // owned here, used by the problems
  std::vector<const ceres::Manifold*> manifold_of;           // per block (nullptr: none)
  std::vector<double*> blocks;                               // non-constant blocks
  int count = 0;                                             // tangent dimensions
  std::vector<std::array<int, 3>> column;                    // per block and component; -1 if held
};

/// The Jacobian columns of the free components (FreeParameters::column and ::count): the
/// components in block order, held ones skipped.
FreeParameters free_columns(const ParameterBlocks& pb);

/// free_columns, and the subset manifolds and non-constant blocks of the problem. Throws
/// std::invalid_argument if every parameter is held.
FreeParameters free_parameters(ParameterBlocks& pb);

/// Every parameter block in `problem`, held components constant or on a subset manifold, the
/// others bounded.
void add_parameters(ceres::Problem& problem, ParameterBlocks& pb, const FreeParameters& free);

/// Consecutive positions' residual blocks presented to Ceres as one NormalEquationsCost
/// (normal_equations.hpp) of at least kGroupRows residuals, at most kMaxGroups groups
/// (residual_groups.cpp): without a robust loss (which acts per block, so each point keeps its
/// own) the problem sees these groups instead of the positions.
struct Group {
  std::vector<int> blocks;                    // ParameterBlocks index of each slot
  std::vector<GramMember> members;            // moved into `cost` once it is made
  std::unique_ptr<NormalEquationsCost> cost;  // made when the free parameters are known
};

std::vector<Group> group_residual_blocks(const ParameterBlocks& pb, const std::vector<ResidualBlock>& residual_blocks);

/// A group's Gram columns: its slots' free components (by `free`), in slot order.
GramLayout group_layout(const ParameterBlocks& pb, const FreeParameters& free, const std::vector<int>& blocks);

/// The values of parameter blocks `blocks`, as cost functions read them.
std::vector<const double*> slot_values(const ParameterBlocks& pb, const std::vector<int>& blocks);

/// The same as a problem takes them (it moves them).
std::vector<double*> slot_values(ParameterBlocks& pb, const std::vector<int>& blocks);

/// Adds a group's J^T J (`ne`, in its `layout` of `blocks`) to A, in the columns of `free`.
void add_group_gram(const GramLayout& layout, const std::vector<int>& blocks, const FreeParameters& free,
                    const NormalEquations& ne, Eigen::MatrixXd& A);

/// The groups' normal equations at the parameters' current values in the columns of `free` (a
/// superset of the solver's: before the identification holds any), kept to seed the solver's
/// first evaluation at the same values (seed_groups).
struct StartNormalEquations {
  std::vector<GramLayout> layouts;
  std::vector<NormalEquations> groups;
  Eigen::MatrixXd A;  // J^T J of all groups, in the columns of `free`
};

std::optional<StartNormalEquations> start_normal_equations(const std::vector<Group>& groups, const ParameterBlocks& pb,
                                                           const FreeParameters& free, int num_threads);

/// Makes each group's NormalEquationsCost for the solver's free parameters and adds it to
/// `problem`; with `start` (the groups' normal equations at the current values in columns that
/// include the solver's), the cost starts from them instead of a pass over the rows.
void add_groups(ceres::Problem& problem, ParameterBlocks& pb, const FreeParameters& free, std::vector<Group>& groups,
                const std::optional<StartNormalEquations>& start);

/// Adds each residual block to `problem` with `loss` (the problems of a robust loss and of
/// covariance_from_ceres).
void add_point_blocks(ceres::Problem& problem, ParameterBlocks& pb, const std::vector<ResidualBlock>& residual_blocks,
                      ceres::LossFunction* loss);

}  // namespace rtsceres::refinement
