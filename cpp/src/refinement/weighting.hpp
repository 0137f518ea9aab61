// The observations as the refinement weighs them: checked, each point's weight times its tool's,
// and for generalised least squares the whitening of each control position's points.
#pragma once

#include <cstddef>
#include <map>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "rtsceres/kinematics/kinematic_model.hpp"
#include "rtsceres/refinement/optimize.hpp"

namespace rtsceres::refinement {

/// Throws std::invalid_argument for bad options, a bad start model or no observations.
void validate_problem(const KinematicModel& start, const std::vector<Observation>& observations,
                      const OptimizeOptions& options);

/// The observations as the cost sees them: each point's weight times its tool's weight, and the
/// tools with a point of positive weight, in name order (the order of their parameter blocks).
struct WeightedObservations {
  std::vector<double> weight;
  std::vector<std::string> tools;
  std::map<std::string, int> tool_index;  // into `tools`
  /// Each observation's index into `tools` (-1 for one of weight 0), so that the later stages
  /// look a point's tool up by index, not by name.
  std::vector<int> tool_of;
  /// The model's camera of each of `tools` (null for a tool without one).
  std::vector<const CameraIntrinsics*> cameras;
};

/// Throws std::invalid_argument, naming the observation, for a bad one.
WeightedObservations weigh_observations(const KinematicModel& start, const std::vector<Observation>& observations,
                                        const OptimizeOptions& options);

/// Generalised least squares: L^-1 of each position's covariance Sigma_p = L L^T (empty without
/// position_covariances).
std::vector<Eigen::MatrixXd> whitening_matrices(const OptimizeOptions& options,
                                                const std::vector<std::vector<std::size_t>>& positions);

}  // namespace rtsceres::refinement
