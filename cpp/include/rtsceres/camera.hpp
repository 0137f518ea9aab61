// Pinhole camera intrinsics (paper eq. 62-63) and the view ray of a pixel (eq. 96).
#pragma once

#include <Eigen/Core>

namespace rtsceres {

/// K = [[fu, skew, cu], [0, fv, cv], [0, 0, 1]] in pixels; pixel centres at integer coordinates.
/// width and height (pixels) bound the image; 0 means unknown.
struct CameraIntrinsics {
  double fu = 1.0;
  double fv = 1.0;
  double skew = 0.0;
  double cu = 0.0;
  double cv = 0.0;
  int width = 0;
  int height = 0;

  /// The calibration matrix K (eq. 63).
  Eigen::Matrix3d K() const;
  /// Unit direction, in the camera frame, of the view ray through pixel (u, v):
  /// K^-1 [u, v, 1]^T normalised (the direction part of eq. 96). z is the principal ray.
  Eigen::Vector3d ray(double u, double v) const;
  /// Pixel of a camera-frame point with z > 0: u = (fu x + skew y) / z + cu, v = fv y / z + cv.
  Eigen::Vector2d project(const Eigen::Vector3d& point) const;
  /// Throws std::invalid_argument unless finite with fu, fv > 0 and width, height >= 0.
  void validate() const;
};

}  // namespace rtsceres
