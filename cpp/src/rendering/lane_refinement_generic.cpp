// The refinement of a packet's hits for any CPU: one lane at a time (lane_refinement.hpp).
#include "rendering/lane_refinement.hpp"

namespace rtsceres::detail {

void refine_lanes_generic(const LaneInputs& in, std::size_t lanes, double* t, double* b1, double* b2) {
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

}  // namespace rtsceres::detail
