#include "rtsceres/sensor_corrections.hpp"

#include <cmath>
#include <limits>
#include <set>
#include <stdexcept>

namespace rtsceres {
namespace {

constexpr double kTwoPi = 6.28318530717958647692;
constexpr double kEps = std::numeric_limits<double>::epsilon();

/// Newton on reading(x) = target, x_0 = target - e(target); stops when a step is at round-off of
/// |x| (the error of the previous iterate is then of the order of its square: far below it).
template <typename Error, typename Slope>
double invert(double target, Error&& error, Slope&& slope) {
  double x = target - error(target);
  for (int it = 0; it < kSensorInverseMaxIterations; ++it) {
    const double step = (x + error(x) - target) / (1.0 + slope(x));
    x -= step;
    if (!(std::abs(step) > 4.0 * kEps * (1.0 + std::abs(x)))) break;
  }
  return x;
}

}  // namespace

bool EncoderError::is_zero() const {
  for (const auto& h : harmonics)
    if (h.cos_coefficient != 0.0 || h.sin_coefficient != 0.0) return false;
  return true;
}

double EncoderError::error(double psi) const {
  double e = 0.0;
  for (const auto& h : harmonics) {
    const double a = h.harmonic * psi;
    e += h.cos_coefficient * std::cos(a) + h.sin_coefficient * std::sin(a);
  }
  return e;
}

double EncoderError::slope(double psi) const {
  double s = 0.0;
  for (const auto& h : harmonics) {
    const double a = h.harmonic * psi;
    s += h.harmonic * (h.sin_coefficient * std::cos(a) - h.cos_coefficient * std::sin(a));
  }
  return s;
}

double EncoderError::true_angle(double q) const {
  if (is_zero()) return q;
  return invert(q, [this](double x) { return error(x); }, [this](double x) { return slope(x); });
}

void EncoderError::validate(const std::string& what) const {
  std::set<int> seen;
  double bound = 0.0;
  for (const auto& h : harmonics) {
    if (h.harmonic < 1)
      throw std::invalid_argument(what + ": encoder harmonics must be >= 1 (a constant offset is the joint's "
                                  "gamma_offset), got " + std::to_string(h.harmonic));
    if (!seen.insert(h.harmonic).second)
      throw std::invalid_argument(what + ": encoder harmonic " + std::to_string(h.harmonic) +
                                  " is given twice; give each harmonic once");
    if (!(std::isfinite(h.cos_coefficient) && std::isfinite(h.sin_coefficient)))
      throw std::invalid_argument(what + ": encoder harmonic " + std::to_string(h.harmonic) +
                                  " has a NaN or Inf coefficient");
    bound += h.harmonic * std::hypot(h.cos_coefficient, h.sin_coefficient);
  }
  if (!(bound <= kMaxSensorErrorSlope))
    throw std::invalid_argument(what + ": the encoder error is too large to be an error of the reading (its slope "
                                "sum_h h * amplitude_h = " + std::to_string(bound) + " exceeds " +
                                std::to_string(kMaxSensorErrorSlope) + "); give the coefficients in radians");
}

double EdmError::error(double d) const {
  double e = scale_ppm * 1e-6 * d;
  if (cyclic_cos != 0.0 || cyclic_sin != 0.0) {
    const double a = kTwoPi * d / cyclic_wavelength;
    e += cyclic_cos * std::cos(a) + cyclic_sin * std::sin(a);
  }
  return e;
}

double EdmError::slope(double d) const {
  double s = scale_ppm * 1e-6;
  if (cyclic_cos != 0.0 || cyclic_sin != 0.0) {
    const double k = kTwoPi / cyclic_wavelength, a = k * d;
    s += k * (cyclic_sin * std::cos(a) - cyclic_cos * std::sin(a));
  }
  return s;
}

double EdmError::true_distance(double reading) const {
  if (is_zero()) return reading;
  return invert(reading, [this](double x) { return error(x); }, [this](double x) { return slope(x); });
}

void EdmError::validate() const {
  if (!(std::isfinite(scale_ppm) && std::isfinite(cyclic_wavelength) && std::isfinite(cyclic_cos) &&
        std::isfinite(cyclic_sin)))
    throw std::invalid_argument("EDM error contains NaN or Inf; pass finite scale_ppm, cyclic_wavelength (m), "
                                "cyclic_cos and cyclic_sin (m)");
  const bool cyclic = cyclic_cos != 0.0 || cyclic_sin != 0.0;
  if (cyclic_wavelength < 0.0 || (cyclic && !(cyclic_wavelength > 0.0)))
    throw std::invalid_argument("EDM cyclic_wavelength must be > 0 m when a cyclic error is given (0 = none), got " +
                                std::to_string(cyclic_wavelength));
  const double bound =
      std::abs(scale_ppm) * 1e-6 + (cyclic ? kTwoPi * std::hypot(cyclic_cos, cyclic_sin) / cyclic_wavelength : 0.0);
  if (!(bound <= kMaxSensorErrorSlope))
    throw std::invalid_argument("the EDM error is too large to be an error of the reading (its slope bound " +
                                std::to_string(bound) + " exceeds " + std::to_string(kMaxSensorErrorSlope) +
                                "); give scale_ppm in ppm and the cyclic amplitude in metres");
}

}  // namespace rtsceres
