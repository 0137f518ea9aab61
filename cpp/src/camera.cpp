#include "rtsceres/camera.hpp"

#include <cmath>
#include <string>

#include "rtsceres/errors.hpp"

namespace rtsceres {

Eigen::Matrix3d CameraIntrinsics::K() const {
  Eigen::Matrix3d k;
  k << fu, skew, cu, 0.0, fv, cv, 0.0, 0.0, 1.0;
  return k;
}

Eigen::Vector3d CameraIntrinsics::ray(double u, double v) const {
  // K^-1 [u v 1]: y = (v - cv) / fv, x = (u - cu - skew y) / fu; triangular, so exact to round-off.
  const double y = (v - cv) / fv;
  const double x = (u - cu - skew * y) / fu;
  const Eigen::Vector3d r(x, y, 1.0);
  const double n2 = r.squaredNorm();  // >= 1; overflows only for pixels beyond ~1e154 focal lengths
  return std::isfinite(n2) ? Eigen::Vector3d(r / std::sqrt(n2)) : r.stableNormalized();
}

Eigen::Vector2d CameraIntrinsics::project(const Eigen::Vector3d& point) const {
  const double x = point.x() / point.z(), y = point.y() / point.z();
  return {fu * x + skew * y + cu, fv * y + cv};
}

void CameraIntrinsics::validate() const {
  // Called on every batched call: build the messages only on failure.
  if (!(std::isfinite(fu) && std::isfinite(fv) && std::isfinite(skew) && std::isfinite(cu) && std::isfinite(cv)))
    throw std::invalid_argument("camera intrinsics contain NaN or Inf; pass finite fu, fv, skew, cu, cv");
  if (!(fu > 0.0 && fv > 0.0))
    throw std::invalid_argument("camera focal lengths fu and fv must be positive pixels, got fu = " +
                                std::to_string(fu) + ", fv = " + std::to_string(fv));
  if (width < 0 || height < 0)
    throw std::invalid_argument("camera image width and height must be >= 0 pixels (0 = unknown)");
}

}  // namespace rtsceres
