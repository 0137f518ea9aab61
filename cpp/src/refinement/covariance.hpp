// The diagnostics of the refinement from the Jacobian J of the weighted residuals: its R factor
// (J^T J = R^T R), rank and condition, and the covariance of the parameters carried to the
// standard deviations of the table of eq. 99.
#pragma once

#include <optional>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <ceres/loss_function.h>

#include "linear_algebra/jacobi_svd.hpp"
#include "refinement/parameter_blocks.hpp"
#include "refinement/residual_groups.hpp"
#include "rtsceres/refinement/optimize.hpp"

namespace rtsceres::refinement {

/// The R factor of the weighted residuals' Jacobian J (J^T J = R^T R) at the parameters' current
/// values, in the solver's coordinates, each point's rows scaled by sqrt(rho'(s)) of the robust
/// loss (the reweighting of iteratively reweighted least squares): from the Gram matrix where J
/// is well conditioned, else by Householder QR.
/// `gram` is J^T J if the caller has it.
Eigen::MatrixXd jacobian_r_factor(const std::vector<ResidualBlock>& residual_blocks, const ParameterBlocks& pb,
                                  const FreeParameters& free, const ceres::LossFunction* loss,
                                  std::optional<Eigen::MatrixXd> gram = std::nullopt);

/// J^T J at the parameters' current values from the groups' last evaluations (the solver's last
/// Jacobian is at its solution), in the free columns; nothing without groups or if one was last
/// evaluated elsewhere.
std::optional<Eigen::MatrixXd> cached_gram(const std::vector<Group>& groups, const ParameterBlocks& pb,
                                           const FreeParameters& free);

/// The singular value decomposition R = U S V^T of an R factor, with V (for covariance_from_qr).
Eigen::JacobiSVD<Eigen::MatrixXd> r_factor_svd(const Eigen::MatrixXd& R);

/// The largest singular value of R.
double largest_singular_value(const Eigen::MatrixXd& R);

/// Rank and condition of J from its singular values (those of R).
void report_singular_values(const Eigen::VectorXd& sv, OptimizeResult& result);

/// Why there are no standard deviations, or an empty string if they can be computed.
std::string why_no_standard_deviations(const OptimizeOptions& options, const OptimizeResult& result);

/// Covariance of each free parameter block in its Ceres coordinates (zeros where held), indexed
/// like the blocks (empty for constant blocks).
using BlockCovariances = std::vector<Eigen::MatrixXd>;

/// (J^T J)^-1 = V S^-2 V^T from the SVD of R = U S V^T.
BlockCovariances covariance_from_qr(const Eigen::JacobiSVD<Eigen::MatrixXd>& svd, const ParameterBlocks& pb,
                                    const FreeParameters& free);

/// The same from ceres::Covariance (DENSE_SVD) on a problem of the positions' own residual
/// blocks (not their normal equations, whose rounding would hide the comparison's point: an
/// independent factorisation of the same Jacobian); std::nullopt if it fails.
std::optional<BlockCovariances> covariance_from_ceres(ParameterBlocks& pb, const FreeParameters& free,
                                                      const std::vector<ResidualBlock>& residual_blocks,
                                                      ceres::LossFunction* loss);

/// Standard deviations of the table parameters: the block covariances carried to the Euler
/// angles, scaled by `variance`; 0 for held parameters.
Eigen::VectorXd standard_deviations(const ParameterBlocks& pb, const BlockCovariances& covariances,
                                    const EulerTable& table, Rotations mode, double variance);

}  // namespace rtsceres::refinement
