// Least-squares plane fit by SVD (paper Sec. 3.1.3, eq. 13-21).
#include "rtsceres/extraction/plane_fit.hpp"

#include <cmath>
#include <string>

#include <Eigen/LU>

#include "linear_algebra/jacobi_svd.hpp"
#include "rtsceres/errors.hpp"

namespace rtsceres {

PlaneFit fit_plane(const Eigen::Ref<const Eigen::Matrix3Xd>& points) {
  const Eigen::Index n = points.cols();
  require(n >= 3, "fit_plane: need at least 3 points to define a plane, got " +
                      std::to_string(n) + "; record more points");
  require_finite(points, "fit_plane: points");

  PlaneFit fit;
  fit.centroid = points.rowwise().mean();                               // eq. 14
  const Eigen::Matrix3Xd centred = points.colwise() - fit.centroid;     // Ā, eq. 17
  fit.scale = centred.cwiseAbs().maxCoeff();                            // k, eq. 19
  require(std::isfinite(fit.scale),
          "fit_plane: centring the points overflows (coordinates near the double range); "
          "shift or rescale the points");
  const double magnitude = points.cwiseAbs().maxCoeff();
  require(fit.scale > kPlaneCoincidentTolerance * magnitude,
          "fit_plane: all points coincide, the plane is undefined; pass points that span a "
          "plane (e.g. record a joint over a range of control values)");

  const Eigen::Matrix3Xd normalised = centred / fit.scale;              // Ã, eq. 19
  const Eigen::JacobiSVD<Eigen::Matrix3Xd> svd(normalised, Eigen::ComputeFullU);  // eq. 15
  const Eigen::Vector3d& sv = svd.singularValues();
  require(sv(1) > kPlaneCollinearTolerance * sv(0),
          "fit_plane: points are collinear, the plane is undefined; pass points that are not "
          "on one line (e.g. record over a larger range of control values)");

  // eq. 20: U's columns are the principal directions; flipping the third *column* by det U
  // (B = U diag(1, 1, det U)) makes B a proper rotation with b3 = ±u3 = normal.
  Eigen::Matrix3d basis = svd.matrixU();
  if (basis.determinant() < 0.0) basis.col(2) = -basis.col(2);
  fit.basis = basis;
  fit.normal = basis.col(2);                                            // eq. 21, n = b3
  fit.rms_distance = std::sqrt((fit.normal.transpose() * centred).squaredNorm() /
                               static_cast<double>(n));
  return fit;
}

}  // namespace rtsceres
