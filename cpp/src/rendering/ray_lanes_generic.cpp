// The lane kernels of a ray packet for any CPU: one lane at a time (ray_lanes.hpp).
#include <cmath>
#include <limits>

#include "rendering/ray_lanes.hpp"

namespace rtsceres::detail {
namespace {

bool valid(const double* rays, std::size_t lanes) {
  bool ok = true;
  for (std::size_t k = 0; k < lanes; ++k) {
    // x - x is 0 exactly for a finite x, NaN for an infinite or NaN one.
    bool finite = true;
    for (int c = 0; c < 6; ++c) finite &= rays[c * lanes + k] - rays[c * lanes + k] == 0.0;
    const double* d = rays + 3 * lanes;
    ok &= finite & !((d[k] == 0.0) & (d[lanes + k] == 0.0) & (d[2 * lanes + k] == 0.0));
  }
  return ok;
}

bool normalise(double* rays, std::size_t lanes) {
  double* dx = rays + 3 * lanes;
  double* dy = dx + lanes;
  double* dz = dy + lanes;
  double inv[kMaxLanes];
  bool ok = true;
  for (std::size_t k = 0; k < lanes; ++k) {
    inv[k] = 1.0 / std::sqrt(dx[k] * dx[k] + dy[k] * dy[k] + dz[k] * dz[k]);
    ok &= (inv[k] > 0.0) & (inv[k] < std::numeric_limits<double>::infinity());
  }
  if (!ok) return false;
  for (std::size_t k = 0; k < lanes; ++k) dx[k] *= inv[k], dy[k] *= inv[k], dz[k] *= inv[k];
  return true;
}

void to_float(const double* in, std::size_t n, float* out) {
  for (std::size_t i = 0; i < n; ++i) out[i] = static_cast<float>(in[i]);
}

void refine(const LaneInputs& in, std::size_t lanes, double* t, double* b1, double* b2) {
  for (std::size_t k = 0; k < lanes; ++k) {
    const double dx = in.dx[k], dy = in.dy[k], dz = in.dz[k];
    const double e1x = in.e1x[k], e1y = in.e1y[k], e1z = in.e1z[k];
    const double e2x = in.e2x[k], e2y = in.e2y[k], e2z = in.e2z[k];
    const double px = dy * e2z - dz * e2y, py = dz * e2x - dx * e2z, pz = dx * e2y - dy * e2x;   // d x e2
    const double det = px * e1x + py * e1y + pz * e1z;
    const double e1n = e1x * e1x + e1y * e1y + e1z * e1z, e2n = e2x * e2x + e2y * e2y + e2z * e2z;
    const bool grazing = !(det * det > 1e-28 * e1n * e2n);
    const double sx = in.ox[k] - in.v0x[k], sy = in.oy[k] - in.v0y[k], sz = in.oz[k] - in.v0z[k];
    const double qx = sy * e1z - sz * e1y, qy = sz * e1x - sx * e1z, qz = sx * e1y - sy * e1x;   // s x e1
    const double inv_det = 1.0 / (grazing ? 1.0 : det);   // no division by zero on a grazing lane
    const double along = (qx * e2x + qy * e2y + qz * e2z) * inv_det;
    t[k] = grazing ? static_cast<double>(in.t[k]) : (along > 0.0 ? along : 0.0);   // max(0, t); 0 for NaN
    b1[k] = grazing ? static_cast<double>(in.u[k]) : (px * sx + py * sy + pz * sz) * inv_det;
    b2[k] = grazing ? static_cast<double>(in.v[k]) : (qx * dx + qy * dy + qz * dz) * inv_det;
  }
}

}  // namespace

const LaneKernels kGenericLaneKernels{valid, normalise, to_float, refine};

}  // namespace rtsceres::detail
