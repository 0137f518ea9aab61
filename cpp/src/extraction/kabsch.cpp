// Least-squares rigid transform by SVD (Kabsch / Arun; paper Sec. 3.1.9, eq. 51-60).
#include "rtsceres/extraction/kabsch.hpp"

#include <cmath>
#include <string>

#include <Eigen/LU>

#include "linear_algebra/jacobi_svd.hpp"
#include "rtsceres/errors.hpp"

namespace rtsceres {
namespace {

// Singular values (descending) of a centred 3 x N point set.
Eigen::Vector3d singular_values(const Eigen::Matrix3Xd& centred) {
  return Eigen::JacobiSVD<Eigen::Matrix3Xd>(centred).singularValues();
}

}  // namespace

Eigen::Matrix4d kabsch(const Eigen::Ref<const Eigen::Matrix3Xd>& a,
                       const Eigen::Ref<const Eigen::Matrix3Xd>& b) {
  require(a.cols() == b.cols(), "kabsch: a and b must hold the same number of corresponding "
                                "points, got " + std::to_string(a.cols()) + " and " +
                                    std::to_string(b.cols()));
  require(a.cols() >= 3, "kabsch: need at least 3 corresponding points, got " +
                             std::to_string(a.cols()));
  require_finite(a, "kabsch: a");
  require_finite(b, "kabsch: b");

  const Eigen::Vector3d a_mean = a.rowwise().mean();   // eq. 52
  const Eigen::Vector3d b_mean = b.rowwise().mean();
  // Centred points, each set divided by its largest absolute coordinate: H only changes by a
  // positive factor (same U, V, hence same R), and cannot overflow or underflow.
  Eigen::Matrix3Xd ac = a.colwise() - a_mean;
  Eigen::Matrix3Xd bc = b.colwise() - b_mean;
  const double ka = ac.cwiseAbs().maxCoeff(), kb = bc.cwiseAbs().maxCoeff();
  require(std::isfinite(ka) && std::isfinite(kb),
          "kabsch: centring the points overflows (coordinates near the double range); shift or "
          "rescale the points");
  require(ka > 0.0, "kabsch: the points of a are coincident or collinear, so the rotation is "
                    "undefined; pass at least 3 non-collinear points");
  require(kb > 0.0, "kabsch: the points of b are coincident or collinear, so the rotation is "
                    "undefined; pass at least 3 non-collinear points");
  ac /= ka;
  bc /= kb;

  const Eigen::Vector3d sa = singular_values(ac);
  const Eigen::Vector3d sb = singular_values(bc);
  require(sa(1) > kKabschRankTolerance * sa(0),
          "kabsch: the points of a are coincident or collinear, so the rotation is undefined; "
          "pass at least 3 non-collinear points");
  require(sb(1) > kKabschRankTolerance * sb(0),
          "kabsch: the points of b are coincident or collinear, so the rotation is undefined; "
          "pass at least 3 non-collinear points");

  const Eigen::Matrix3d h = ac * bc.transpose();        // eq. 53: sum (a_i - ā)(b_i - b̄)^T
  const Eigen::JacobiSVD<Eigen::Matrix3d> svd(h, Eigen::ComputeFullU | Eigen::ComputeFullV);
  // For b = R a + t, s2(H) / (s1(a) s1(b)) = (s2(a) / s1(a))^2, so this fires only for
  // correspondences that do not determine a rotation (e.g. uncorrelated point sets).
  require(svd.singularValues()(1) >
              kKabschRankTolerance * kKabschRankTolerance * sa(0) * sb(0),
          "kabsch: the cross-covariance of a and b has rank < 2, the correspondences determine "
          "no rotation; check that a_i and b_i are corresponding points");

  const Eigen::Matrix3d& u = svd.matrixU();
  const Eigen::Matrix3d& v = svd.matrixV();
  Eigen::Vector3d correction(1.0, 1.0, (v * u.transpose()).determinant() < 0.0 ? -1.0 : 1.0);
  const Eigen::Matrix3d r = v * correction.asDiagonal() * u.transpose();   // eq. 59

  Eigen::Matrix4d m = Eigen::Matrix4d::Identity();
  m.topLeftCorner<3, 3>() = r;
  m.topRightCorner<3, 1>() = b_mean - r * a_mean;        // eq. 60
  require(m.allFinite(), "kabsch: the translation overflows the double range; shift the points");
  return m;
}

}  // namespace rtsceres
