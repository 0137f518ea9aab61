// The lane kernels of a ray packet for any CPU: one lane at a time (ray_lanes.hpp).
#include <algorithm>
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

bool normalise(double* rays, std::size_t lanes, double* inverse_lengths) {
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
  if (inverse_lengths)
    for (std::size_t k = 0; k < lanes; ++k) inverse_lengths[k] = inv[k];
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

void transpose_rays(const double* origins, const double* directions, std::size_t lanes, double* rays) {
  for (std::size_t k = 0; k < lanes; ++k)
    for (std::size_t c = 0; c < 3; ++c) {
      rays[c * lanes + k] = origins[3 * k + c];
      rays[(3 + c) * lanes + k] = directions[3 * k + c];
    }
}

void gather_frames(const double* const* frames, std::size_t lanes, double* triangles, double* nx, double* ny,
                   double* nz) {
  for (std::size_t k = 0; k < lanes; ++k) {
    const double* f = frames[k];
    for (std::size_t i = 0; i < 9; ++i) triangles[i * lanes + k] = f[i];
    nx[k] = f[9], ny[k] = f[10], nz[k] = f[11];
  }
}

void write_hits(const LaneResults& in, std::size_t n, const HitOutputs& out) {
  constexpr unsigned kMiss = ~0u;   // RTC_INVALID_GEOMETRY_ID
  for (std::size_t k = 0; k < n; ++k) {
    const bool hit = in.geometry[k] != kMiss;
    out.distance[k] = hit ? in.t[k] : std::numeric_limits<double>::infinity();
    out.geometry[k] = hit ? static_cast<std::int32_t>(in.geometry[k]) : -1;
    out.primitive[k] = hit ? static_cast<std::int32_t>(in.primitive[k]) : -1;   // Embree leaves a miss's as it was
    out.barycentric[2 * k] = hit ? in.b1[k] : 0.0;
    out.barycentric[2 * k + 1] = hit ? in.b2[k] : 0.0;
    out.cosine[k] = hit ? std::min(1.0, std::abs(in.dn[k])) : 0.0;   // ray_packets.hpp's incidence_cosine
  }
}

bool pinhole_rays(const PinholeTile& tile, std::size_t lanes, double* directions, double* inverse_lengths,
                  float* floats) {
  double* dx = directions;
  double* dy = dx + lanes;
  double* dz = dy + lanes;
  for (std::size_t k = 0; k < lanes; ++k) {
    const double* row = tile.rows + 4 * (k / 4);
    const double xn = (tile.columns[k % 4] - row[0]) * tile.inv_fu;
    dx[k] = xn * tile.r0[0] + row[1] + tile.r2[0];
    dy[k] = xn * tile.r0[1] + row[2] + tile.r2[1];
    dz[k] = xn * tile.r0[2] + row[3] + tile.r2[2];
  }
  double inv[kMaxLanes];
  bool ok = true;
  for (std::size_t k = 0; k < lanes; ++k) {   // normalise's operations
    inv[k] = 1.0 / std::sqrt(dx[k] * dx[k] + dy[k] * dy[k] + dz[k] * dz[k]);
    ok &= (inv[k] > 0.0) & (inv[k] < std::numeric_limits<double>::infinity());
  }
  if (!ok) return false;
  for (std::size_t k = 0; k < lanes; ++k) {
    dx[k] *= inv[k], dy[k] *= inv[k], dz[k] *= inv[k];
    inverse_lengths[k] = inv[k];
  }
  to_float(directions, 3 * lanes, floats);
  return true;
}

void refine_one(const double* rays, const double* frame, const float* tfar, const float* u, const float* v,
                std::size_t lanes, double* t, double* b1, double* b2) {
  double tri[9 * kMaxLanes];
  for (std::size_t i = 0; i < 9; ++i)
    for (std::size_t k = 0; k < lanes; ++k) tri[i * lanes + k] = frame[i];
  const double* r = rays;
  const std::size_t n = lanes;
  const LaneInputs in{r,          r + n,      r + 2 * n,  r + 3 * n,  r + 4 * n,  r + 5 * n,
                      tri,        tri + n,    tri + 2 * n, tri + 3 * n, tri + 4 * n, tri + 5 * n,
                      tri + 6 * n, tri + 7 * n, tri + 8 * n, tfar,      u,          v};
  refine(in, lanes, t, b1, b2);
}

void write_tile(const unsigned* geometry, const double* t, const double* axial, std::size_t lanes,
                const TileOutputs& out) {
  constexpr unsigned kMiss = ~0u;   // RTC_INVALID_GEOMETRY_ID
  constexpr double kInf = std::numeric_limits<double>::infinity();
  for (std::size_t k = 0; k < lanes; ++k) {
    const std::size_t r = k / 4, c = k % 4, b = r * out.band_stride + c, i = r * out.stride + c;
    const bool hit = geometry[k] != kMiss;
    out.band_hit[b] = static_cast<std::int32_t>(geometry[k]);
    if (out.hit) out.hit[i] = static_cast<std::int32_t>(geometry[k]);
    if (out.distance) out.distance[i] = hit ? t[k] : kInf;
    if (out.depth) out.depth[i] = hit ? t[k] * axial[k] : kInf;
  }
}

void texture_one(const double* b1, const double* b2, const double* uv, std::size_t lanes, double* texture,
                 std::size_t stride) {
  for (std::size_t k = 0; k < lanes; ++k) {
    double* st = texture + (k / 4) * stride + 2 * (k % 4);
    const double w0 = 1.0 - b1[k] - b2[k];
    st[0] = w0 * uv[0] + b1[k] * uv[2] + b2[k] * uv[4];
    st[1] = w0 * uv[1] + b1[k] * uv[3] + b2[k] * uv[5];
  }
}

void bilinear(const TextureLookup& texture, const double* st, std::size_t n, double* values) {
  for (std::size_t j = 0; j < n; ++j) values[j] = bilinear_one(texture, st[2 * j], st[2 * j + 1]);
}

bool prepare_rays(const double* origins, const double* directions, std::size_t lanes, double* rays,
                  float* origin_floats, float* direction_floats) {
  transpose_rays(origins, directions, lanes, rays);
  if (!valid(rays, lanes) || !normalise(rays, lanes, nullptr)) return false;
  to_float(rays, 3 * lanes, origin_floats);
  to_float(rays + 3 * lanes, 3 * lanes, direction_floats);
  return true;
}

}  // namespace

const LaneKernels kGenericLaneKernels{valid,       normalise,   to_float,     refine,     transpose_rays,
                                      gather_frames, write_hits, pinhole_rays, refine_one, write_tile,
                                      bilinear,    texture_one,  prepare_rays};

}  // namespace rtsceres::detail
