// The sensor terms of the refinement: the true control angles, EDM distances and camera rays of
// an observation's readings as functions of the encoder, EDM and lens parameters (the inverses
// of sensor_corrections.hpp and lens_distortion.hpp), with their derivatives.
//
// Each inverse solves g(x, c) = reading for x by Newton's method in double precision. Its
// derivative by the parameters c follows from the implicit function theorem,
//   dx/dc = -(dg/dx)^-1 dg/dc,
// which the analytic Jacobians use directly. For automatic differentiation the converged x_0 is
// followed by one Newton step in the Jet type, x = x_0 - (dg/dx)^-1 (g(x_0, c) - reading): its
// value is x_0 (the bracket is zero to round-off) and its derivative exactly the one above.
//
// Private to the library (optimize_cost.cpp and the gradient-checker tests).
#pragma once

#include <cmath>
#include <vector>

#include <Eigen/Core>
#include <Eigen/LU>

#include "rtsceres/sensors/lens_distortion.hpp"
#include "rtsceres/sensors/sensor_corrections.hpp"

namespace rtsceres {

/// Parameter block sizes of the sensor terms.
constexpr int kHarmonicBlockSize = 2;      ///< (cos_coefficient, sin_coefficient) of one harmonic, rad
constexpr int kEdmScaleBlockSize = 1;      ///< scale_ppm
constexpr int kEdmCyclicBlockSize = 2;     ///< (cyclic_cos, cyclic_sin), m
constexpr int kRadialBlockSize = 3;        ///< (k1, k2, k3)
constexpr int kTangentialBlockSize = 2;    ///< (p1, p2)
constexpr double kPpm = 1e-6;

/// The plain value of a double or a ceres::Jet.
inline double plain(double x) { return x; }
template <typename J>
auto plain(const J& x) -> decltype(x.a) {
  return x.a;
}

/// e(psi) = sum_i c_i[0] cos(h_i psi) + c_i[1] sin(h_i psi) for coefficient blocks c_i (any scalar).
template <typename T>
T encoder_error(const std::vector<int>& harmonics, const T* const* c, double psi) {
  T e = T(0.0);
  for (std::size_t i = 0; i < harmonics.size(); ++i) {
    const double a = harmonics[i] * psi;
    e += c[i][0] * std::cos(a) + c[i][1] * std::sin(a);
  }
  return e;
}

/// The EncoderError of harmonics `h` with coefficient blocks c_i = (cos, sin).
inline EncoderError encoder(const std::vector<int>& harmonics, const double* const* c) {
  EncoderError e;
  e.harmonics.reserve(harmonics.size());  // one allocation: this runs per joint and position
  for (std::size_t i = 0; i < harmonics.size(); ++i) e.harmonics.push_back({harmonics[i], c[i][0], c[i][1]});
  return e;
}

/// The true angle psi of reading q (psi + e(psi) = q, EncoderError::true_angle) and
/// *denominator = 1 + e'(psi). False if the coefficients break the slope bound
/// (kMaxSensorErrorSlope: then the inverse may not be unique): the solver then rejects the step.
inline bool encoder_true_angle(const std::vector<int>& harmonics, const double* const* c, double q, double* psi,
                               double* denominator) {
  double slope_bound = 0.0;
  for (std::size_t i = 0; i < harmonics.size(); ++i) slope_bound += harmonics[i] * std::hypot(c[i][0], c[i][1]);
  if (!(slope_bound <= kMaxSensorErrorSlope)) return false;
  const EncoderError e = encoder(harmonics, c);
  *psi = e.true_angle(q);
  *denominator = 1.0 + e.slope(*psi);
  return std::isfinite(*psi);
}

/// The EDM error e(d) = scale 1e-6 d + cc cos(2 pi d / w) + cs sin(2 pi d / w) (any scalar);
/// `cyclic` may be null (no cyclic term).
template <typename T>
T edm_error(const T* scale, const T* cyclic, double wavelength, double d) {
  T e = scale[0] * (kPpm * d);
  if (cyclic) {
    const double a = 2.0 * M_PI * d / wavelength;
    e += cyclic[0] * std::cos(a) + cyclic[1] * std::sin(a);
  }
  return e;
}

/// The true distance d of an EDM reading (d + e(d) = reading, EdmError::true_distance) and
/// *denominator = 1 + e'(d); false as encoder_true_angle.
inline bool edm_true_distance(const double* scale, const double* cyclic, double wavelength, double reading, double* d,
                              double* denominator) {
  EdmError e;
  e.scale_ppm = scale[0];
  if (cyclic) {
    e.cyclic_wavelength = wavelength;
    e.cyclic_cos = cyclic[0];
    e.cyclic_sin = cyclic[1];
  }
  const double slope_bound =
      std::abs(e.scale_ppm) * kPpm + (cyclic ? 2.0 * M_PI / wavelength * std::hypot(cyclic[0], cyclic[1]) : 0.0);
  if (!(slope_bound <= kMaxSensorErrorSlope)) return false;
  *d = e.true_distance(reading);
  *denominator = 1.0 + e.slope(*d);
  return std::isfinite(*d);
}

/// distort(x) of lens_distortion.hpp with coefficients radial = (k1, k2, k3), tangential =
/// (p1, p2) of any scalar type at a double point x.
template <typename T>
Eigen::Matrix<T, 2, 1> distort(const T* radial, const T* tangential, const Eigen::Vector2d& x) {
  const double r2 = x.squaredNorm(), xy = x.x() * x.y();
  const T f = T(1.0) + radial[0] * r2 + radial[1] * (r2 * r2) + radial[2] * (r2 * r2 * r2);
  return {f * x.x() + tangential[0] * (2.0 * xy) + tangential[1] * (r2 + 2.0 * x.x() * x.x()),
          f * x.y() + tangential[0] * (r2 + 2.0 * x.y() * x.y()) + tangential[1] * (2.0 * xy)};
}

/// d distort / d (k1, k2, k3, p1, p2) at x (2 x 5).
inline Eigen::Matrix<double, 2, 5> distortion_parameter_jacobian(const Eigen::Vector2d& x) {
  const double r2 = x.squaredNorm(), r4 = r2 * r2, r6 = r4 * r2, xy = x.x() * x.y();
  Eigen::Matrix<double, 2, 5> D;
  D << x.x() * r2, x.x() * r4, x.x() * r6, 2.0 * xy, r2 + 2.0 * x.x() * x.x(),  //
      x.y() * r2, x.y() * r4, x.y() * r6, r2 + 2.0 * x.y() * x.y(), 2.0 * xy;
  return D;
}

inline LensDistortion lens(const double* radial, const double* tangential) {
  LensDistortion L;
  L.k1 = radial[0];
  L.k2 = radial[1];
  L.k3 = radial[2];
  L.p1 = tangential[0];
  L.p2 = tangential[1];
  return L;
}

/// The tool-frame point at ray length `distance` on the view ray of the normalised distorted
/// coordinates x_d (eq. 96 with lens distortion): distance [x, y, 1] / |[x, y, 1]| with
/// x = undistort(x_d). With `d_local` (3 x 5, optional) also its derivative by
/// (k1, k2, k3, p1, p2). False where undistort fails (a pixel beyond a fold of the lens map).
inline bool pixel_point(const double* radial, const double* tangential, const Eigen::Vector2d& x_d, double distance,
                        Eigen::Vector3d* local, Eigen::Matrix<double, 3, 5>* d_local) {
  const LensDistortion L = lens(radial, tangential);
  Eigen::Vector2d x;
  if (!L.try_undistort(x_d, &x)) return false;
  const Eigen::Vector3d v(x.x(), x.y(), 1.0);
  const double norm = v.norm();
  const Eigen::Vector3d n = v / norm;
  *local = distance * n;
  if (d_local) {
    // d(distance v / |v|) / dx = distance (I - n n^T) / |v| [e_x e_y]; dx/dc = -J^-1 dg/dc.
    const Eigen::Matrix<double, 3, 2> dv = (distance / norm) * (Eigen::Matrix3d::Identity() - n * n.transpose()).leftCols<2>();
    *d_local = dv * (-L.jacobian(x).inverse() * distortion_parameter_jacobian(x));
  }
  return true;
}

}  // namespace rtsceres
