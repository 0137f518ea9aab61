// Circle features (paper Sec. 3.1.3-3.1.4, eq. 21-32).
#include "rtsceres/extraction/circle_fit.hpp"

#include <cmath>
#include <string>

#include <Eigen/Geometry>

#include "linear_algebra/jacobi_svd.hpp"
#include "rtsceres/errors.hpp"
#include "rtsceres/extraction/plane_fit.hpp"

namespace rtsceres {

Circle2D fit_circle_2d(const Eigen::Ref<const Eigen::Matrix2Xd>& points) {
  const Eigen::Index n = points.cols();
  require(n >= 3, "fit_circle_2d: need at least 3 points to define a circle, got " +
                      std::to_string(n) + "; record more points");
  require_finite(points, "fit_circle_2d: points");

  // Centre and normalise (as eq. 19 does for the plane); the least-squares problem of eq. 25 is
  // invariant under this change of coordinates, and it is undone below.
  const Eigen::Vector2d mean = points.rowwise().mean();
  Eigen::Matrix2Xd p = points.colwise() - mean;
  const double k = p.cwiseAbs().maxCoeff();
  require(std::isfinite(k),
          "fit_circle_2d: centring the points overflows (coordinates near the double range); "
          "shift or rescale the points");
  require(k > kCircleCoincidentTolerance * points.cwiseAbs().maxCoeff(),
          "fit_circle_2d: all points coincide, the circle is undefined; pass at least 3 "
          "distinct points on the circle");
  p /= k;

  // eq. 25-26: Ã_c^T x_c = b_c with rows [2 u_i, 2 v_i, 1] and b_i = u_i^2 + v_i^2.
  Eigen::MatrixX3d design(n, 3);
  design.col(0) = 2.0 * p.row(0).transpose();
  design.col(1) = 2.0 * p.row(1).transpose();
  design.col(2).setOnes();
  const Eigen::VectorXd rhs = p.colwise().squaredNorm().transpose();

  // eq. 27-29: SVD and pseudo-inverse.
  // Thin U needs a dynamic column count (Eigen asserts it; release builds would silently misuse
  // a fixed-size V), hence MatrixXd; V is the full 3 x 3 either way.
  const Eigen::JacobiSVD<Eigen::MatrixXd> svd(Eigen::MatrixXd(design), Eigen::ComputeThinU | Eigen::ComputeFullV);
  const Eigen::Vector3d& sv = svd.singularValues();
  require(sv(2) > kCircleCollinearTolerance * sv(0),
          "fit_circle_2d: points are collinear (or fewer than 3 are distinct), no circle passes "
          "through them; pass points on an arc of non-zero curvature");
  const Eigen::Vector3d x =
      svd.matrixV() * (svd.matrixU().transpose() * rhs).cwiseQuotient(sv);  // eq. 28

  const Eigen::Vector2d c = x.head<2>();
  // eq. 30 (2D part): r^2 = k3 + c1^2 + c2^2; k3 = mean |p|^2 > 0 for centred points.
  const double r2 = x(2) + c.squaredNorm();
  require(r2 > 0.0, "fit_circle_2d: the fit gives no real radius; pass points on a circle");

  Circle2D circle;
  circle.center = mean + k * c;
  circle.radius = k * std::sqrt(r2);
  require(circle.center.allFinite() && std::isfinite(circle.radius),
          "fit_circle_2d: the circle overflows the double range (nearly collinear points far "
          "apart); shift or rescale the points");
  return circle;
}

Circle3D fit_circle_3d(const Eigen::Ref<const Eigen::Matrix3Xd>& points) {
  const PlaneFit plane = fit_plane(points);                        // eq. 13-20
  const Eigen::Matrix<double, 2, 3> projection =
      plane.basis.leftCols<2>().transpose();                        // P_c = [b1^T; b2^T], eq. 21
  const Eigen::Matrix3Xd centred = points.colwise() - plane.centroid;
  const Eigen::Matrix2Xd planar = projection * centred;            // A_c = P_c Ā, eq. 21
  const Circle2D circle2 = fit_circle_2d(planar);                  // eq. 22-29

  Circle3D circle;
  circle.center = plane.basis * Eigen::Vector3d(circle2.center(0), circle2.center(1), 0.0) +
                  plane.centroid;                                   // eq. 30
  circle.normal = plane.normal;
  circle.radius = circle2.radius;

  // Distance of x to the circle: height h above the plane and radial offset rho - r in it.
  double sum_sq = 0.0;
  for (Eigen::Index i = 0; i < points.cols(); ++i) {
    const Eigen::Vector3d w = points.col(i) - circle.center;
    const double h = circle.normal.dot(w);
    const double rho = (w - h * circle.normal).norm();
    sum_sq += h * h + (rho - circle.radius) * (rho - circle.radius);
  }
  circle.rms_residual = std::sqrt(sum_sq / static_cast<double>(points.cols()));
  require(circle.center.allFinite() && std::isfinite(circle.rms_residual),
          "fit_circle_3d: the circle overflows the double range; shift or rescale the points");
  return circle;
}

Eigen::Vector3d correct_normal_sign(const Eigen::Vector3d& normal, const Eigen::Vector3d& center,
                                    const Eigen::Vector3d& x1, const Eigen::Vector3d& x2) {
  require_finite(normal, "correct_normal_sign: normal");
  require_finite(center, "correct_normal_sign: center");
  require_finite(x1, "correct_normal_sign: x1");
  require_finite(x2, "correct_normal_sign: x2");
  const double normal_length = normal.norm();
  require(normal_length > 0.0, "correct_normal_sign: normal has zero length; pass a plane normal");

  const Eigen::Vector3d r1 = x1 - center;
  const Eigen::Vector3d r2 = x2 - center;
  const double orientation = r1.cross(r2).dot(normal) / normal_length;  // eq. 31
  require(std::abs(orientation) > kSignCorrectionTolerance * r1.norm() * r2.norm(),
          "correct_normal_sign: x1 and x2 are coincident, diametrically opposite, at the centre "
          "or not around the normal, so the rotation direction is undefined; pass two points "
          "recorded at control values that differ by clearly more than 0 and less than pi");
  return orientation < 0.0 ? Eigen::Vector3d(-normal) : normal;          // eq. 32
}

Circle3D oriented_circle_3d(const Eigen::Ref<const Eigen::Matrix3Xd>& points) {
  Circle3D circle = fit_circle_3d(points);
  circle.normal = correct_normal_sign(circle.normal, circle.center, points.col(0), points.col(1));
  return circle;
}

}  // namespace rtsceres
