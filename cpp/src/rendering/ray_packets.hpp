// Internal to the rendering sources: Embree ray packets of each width behind one template, and the
// double-precision refinement of a hit that every exact path (cast_rays, cast_pixel_rays, the
// pixel centres of render_grey) shares, so that they agree to the bit on the same triangle.
#pragma once

#include <algorithm>
#include <cmath>
#include <limits>

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <embree3/rtcore.h>

#include "rtsceres/rendering/camera_rays.hpp"
#include "rtsceres/rendering/scene_geometry.hpp"

namespace rtsceres::detail {

/// Embree's packet of K rays and hits (K = 4, 8, 16) and its intersect call.
template <int K>
struct Packet;
template <>
struct Packet<4> {
  using RayHit = RTCRayHit4;
  static void intersect(const int* valid, RTCScene s, RTCIntersectContext* c, RayHit* r) { rtcIntersect4(valid, s, c, r); }
};
template <>
struct Packet<8> {
  using RayHit = RTCRayHit8;
  static void intersect(const int* valid, RTCScene s, RTCIntersectContext* c, RayHit* r) { rtcIntersect8(valid, s, c, r); }
};
template <>
struct Packet<16> {
  using RayHit = RTCRayHit16;
  static void intersect(const int* valid, RTCScene s, RTCIntersectContext* c, RayHit* r) {
    rtcIntersect16(valid, s, c, r);
  }
};

/// Lane k of a packet: a ray from `o` along `d` (single precision), nothing hit yet.
template <class RayHit>
inline void set_lane(RayHit& p, int k, const float o[3], const float d[3]) {
  p.ray.org_x[k] = o[0];
  p.ray.org_y[k] = o[1];
  p.ray.org_z[k] = o[2];
  p.ray.dir_x[k] = d[0];
  p.ray.dir_y[k] = d[1];
  p.ray.dir_z[k] = d[2];
  p.ray.tnear[k] = 0.0f;
  p.ray.tfar[k] = std::numeric_limits<float>::infinity();
  p.ray.time[k] = 0.0f;
  p.ray.mask[k] = 0xFFFFFFFFu;
  p.ray.id[k] = static_cast<unsigned>(k);
  p.ray.flags[k] = 0;
  p.hit.geomID[k] = RTC_INVALID_GEOMETRY_ID;
  p.hit.primID[k] = RTC_INVALID_GEOMETRY_ID;
  p.hit.instID[0][k] = RTC_INVALID_GEOMETRY_ID;
}

/// The view rays of a camera without lens distortion in the reference frame: the ray of
/// CameraIntrinsics::ray, (x, y, 1) = K^-1 [u, v, 1], turned by the camera's rotation, from its
/// columns and inverse focal lengths, so that a ray costs a few multiply-adds (not normalised: the
/// casters normalise every ray alike, inverse_length). The same ray as CameraIntrinsics::ray's to
/// double round-off; cast_pixel_rays and render_grey both make their rays so.
struct PinholeRays {
  bool pinhole;
  double inv_fu, inv_fv, cu, cv, skew;
  Eigen::Vector3d r0, r1, r2;
  explicit PinholeRays(const CameraView& c)
      : pinhole(c.intrinsics.distortion.is_zero()), inv_fu(1.0 / c.intrinsics.fu), inv_fv(1.0 / c.intrinsics.fv),
        cu(c.intrinsics.cu), cv(c.intrinsics.cv), skew(c.intrinsics.skew), r0(c.rotation.col(0)),
        r1(c.rotation.col(1)), r2(c.rotation.col(2)) {}
  Eigen::Vector3d direction(double u, double v) const {
    const double yn = (v - cv) * inv_fv, xn = (u - cu - skew * yn) * inv_fu;
    return xn * r0 + yn * r1 + r2;
  }
};

/// 1 / |d| of a direction (three doubles), as every caster normalises its rays (one order of the
/// sums everywhere: the same ray gives the same bits whichever path casts it).
inline double inverse_length(const double* d) { return 1.0 / std::sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]); }

/// d / |d| from inv = inverse_length(d), one multiplication per component; a length whose square
/// leaves the double range (beyond ~1e154 or below ~1e-154) is scaled first.
inline Eigen::Vector3d unit_direction(const double* d, double inv) {
  const Eigen::Vector3d v(d[0], d[1], d[2]);
  return std::isfinite(inv) && inv > 0.0 ? Eigen::Vector3d(v * inv) : v.stableNormalized();
}

/// A hit recomputed in double precision on the triangle Embree found.
struct RefinedHit {
  double distance;   // along the unit direction, >= 0
  double b1, b2;     // barycentric: x = (1 - b1 - b2) v0 + b1 v1 + b2 v2
};

/// Moller-Trumbore on triangle `primitive` of `mesh` for the ray o + t d (d unit), in double
/// precision. Embree decided that the ray hits this triangle; only its parameters are recomputed,
/// without the inside test (a hit within single-precision round-off of an edge stays on this
/// triangle's plane). A ray grazing the plane (det ~ 0 relative to |e1||e2|) has no better double
/// answer than Embree's (t, u, v), which are then kept.
inline RefinedHit refine_hit(const TriangleMesh& mesh, const Eigen::Vector3d& o, const Eigen::Vector3d& d,
                             unsigned primitive, float t_float, float u_float, float v_float) {
  const auto tri = mesh.triangles.col(primitive);
  const Eigen::Vector3d v0 = mesh.vertices.col(tri(0));
  const Eigen::Vector3d e1 = mesh.vertices.col(tri(1)) - v0;
  const Eigen::Vector3d e2 = mesh.vertices.col(tri(2)) - v0;
  const Eigen::Vector3d p = d.cross(e2);
  const double det = p.dot(e1);
  RefinedHit r;
  // The grazing test compares squares: |det| > 1e-14 |e1| |e2| without the two square roots.
  if (!(det * det > 1e-28 * e1.squaredNorm() * e2.squaredNorm())) {
    r.distance = t_float;
    r.b1 = u_float;
    r.b2 = v_float;
  } else {
    const Eigen::Vector3d s = o - v0;
    const Eigen::Vector3d q = s.cross(e1);
    const double inv_det = 1.0 / det;
    r.distance = std::max(0.0, q.dot(e2) * inv_det);
    r.b1 = p.dot(s) * inv_det;
    r.b2 = q.dot(d) * inv_det;
  }
  return r;
}

/// |cos| of the angle between the unit ray direction `d` and the triangle's unit normal `n`
/// (SceneGeometry::unit_normals; 0 for a degenerate triangle, whose n is 0).
inline double incidence_cosine(const Eigen::Vector3d& d, const Eigen::Vector3d& n) {
  return std::min(1.0, std::abs(d.dot(n)));
}

/// The unit normal `n` on the side the ray comes from (normal . d <= 0); 0 for a degenerate triangle.
inline Eigen::Vector3d facing_normal(const Eigen::Vector3d& d, const Eigen::Vector3d& n) {
  return d.dot(n) > 0.0 ? Eigen::Vector3d(-n) : n;
}

/// The mesh's texture coordinates (s, t) at barycentric (b1, b2) of triangle `primitive`.
inline Eigen::Vector2d texture_at(const TriangleMesh& mesh, unsigned primitive, double b1, double b2) {
  const auto tri = mesh.triangles.col(primitive);
  return (1.0 - b1 - b2) * mesh.uv.col(tri(0)) + b1 * mesh.uv.col(tri(1)) + b2 * mesh.uv.col(tri(2));
}

}  // namespace rtsceres::detail
