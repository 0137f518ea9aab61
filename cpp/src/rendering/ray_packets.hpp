// Internal to the rendering sources: Embree ray packets of each width behind one template, the
// double-precision refinement of a hit that every exact path (cast_rays, scan_edm,
// cast_pixel_rays, the pixel centres of render_grey) shares, so that they agree to the bit on the
// same triangle, and the packet cast of rays given by rows that cast_rays and scan_edm share.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <limits>

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <embree3/rtcore.h>
#if defined(__SSE2__)
#include <emmintrin.h>
#endif

#include "rendering/ray_lanes.hpp"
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
  /// direction(u, v)'s terms split by column and row, for rays made a band of rows at a time (the
  /// same operations, so the same bits): a column's u - cu, and a row's skew yn and yn r1 (x, y, z)
  /// into terms[0 .. 3]; then xn = (column - terms[0]) inv_fu, d = xn r0 + terms[1 .. 3] + r2.
  double column_term(double u) const { return u - cu; }
  void row_terms(double v, double* terms) const {
    const double yn = (v - cv) * inv_fv;
    terms[0] = skew * yn, terms[1] = yn * r1.x(), terms[2] = yn * r1.y(), terms[3] = yn * r1.z();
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

/// a . b of two 3-vectors, x + y + z in this order (every path sums the same way: the same hit
/// gives the same bits on each).
inline double dot3(double ax, double ay, double az, double bx, double by, double bz) {
  return ax * bx + ay * by + az * bz;
}

/// K rays in double precision, one array per component (rendering/ray_lanes.hpp's layout: ox,
/// oy, oz, dx, dy, dz, K doubles each).
template <int K>
struct RayLanes {
  alignas(64) double data[6 * K];
  double* ox() { return data; }
  double* oy() { return data + K; }
  double* oz() { return data + 2 * K; }
  double* dx() { return data + 3 * K; }
  double* dy() { return data + 4 * K; }
  double* dz() { return data + 5 * K; }
  const double* ox() const { return data; }
  const double* oy() const { return data + K; }
  const double* oz() const { return data + 2 * K; }
  const double* dx() const { return data + 3 * K; }
  const double* dy() const { return data + 4 * K; }
  const double* dz() const { return data + 5 * K; }
};

/// The frame a missed lane's refinement reads (SceneGeometry::TriangleFrames: all zero).
alignas(64) inline constexpr double kZeroFrame[12] = {};

/// The lanes' directions scaled to unit length (inverse_length and unit_direction, the operations
/// of every caster), all lanes at once by the lane kernel, with each 1 / |d| written to
/// `inverse_lengths` if given; a length whose square leaves the double range takes
/// unit_direction's scaled path.
template <int K>
inline void normalise_lanes(const LaneKernels& kernels, RayLanes<K>& r, double* inverse_lengths = nullptr) {
  if (kernels.normalise(r.data, K, inverse_lengths)) return;
  double *dx = r.dx(), *dy = r.dy(), *dz = r.dz();
  for (int k = 0; k < K; ++k) {
    const double d[3] = {dx[k], dy[k], dz[k]};
    const double inv = inverse_length(d);
    const Eigen::Vector3d u = unit_direction(d, inv);
    dx[k] = u.x(), dy[k] = u.y(), dz[k] = u.z();
    if (inverse_lengths) inverse_lengths[k] = inv;
  }
}

/// The refined hits of a packet's lanes: distance, barycentric, and d . n with the hit triangle's
/// unit normal n (SceneGeometry::triangle_frames) for the cosine and the facing normal.
template <int K>
struct LaneHits {
  alignas(64) double t[K], b1[K], b2[K], dn[K], nx[K], ny[K], nz[K];
};

/// Whether any of K lanes hit (the AND of their geometry ids is all bits set, a miss's id, only if
/// none did), and whether all are on lane 0's triangle.
template <int K>
inline void lane_classes(const unsigned* geometry, const unsigned* primitive, bool& any, bool& one) {
#if defined(__SSE2__)
  const __m128i g0 = _mm_set1_epi32(static_cast<int>(geometry[0])), p0 = _mm_set1_epi32(static_cast<int>(primitive[0]));
  __m128i all = _mm_set1_epi32(-1), differ = _mm_setzero_si128();
  for (int k = 0; k < K; k += 4) {
    const __m128i g = _mm_loadu_si128(reinterpret_cast<const __m128i*>(geometry + k));
    const __m128i p = _mm_loadu_si128(reinterpret_cast<const __m128i*>(primitive + k));
    all = _mm_and_si128(all, g);
    differ = _mm_or_si128(differ, _mm_or_si128(_mm_xor_si128(g, g0), _mm_xor_si128(p, p0)));
  }
  any = _mm_movemask_epi8(_mm_cmpeq_epi32(all, _mm_set1_epi32(-1))) != 0xFFFF;
  one = _mm_movemask_epi8(_mm_cmpeq_epi32(differ, _mm_setzero_si128())) == 0xFFFF;
#else
  unsigned all = ~0u, differ = 0;
  for (int k = 0; k < K; ++k) {
    all &= geometry[k];
    differ |= (geometry[k] ^ geometry[0]) | (primitive[k] ^ primitive[0]);
  }
  any = all != RTC_INVALID_GEOMETRY_ID;
  one = differ == 0;
#endif
}

/// The hits of an intersected packet's lanes (rays `r`, unit directions) recomputed in double
/// precision on the triangles Embree found (Moller-Trumbore, rendering/ray_lanes.hpp): the
/// triangles are gathered lane by lane (or, when every lane is on one triangle, its frame read
/// once), then all lanes refined at once by the variant for this CPU. Embree decided that each
/// ray hits its triangle; only the parameters are recomputed, without the inside test (a hit
/// within single-precision round-off of an edge stays on this triangle's plane). A lane without
/// a hit gets unspecified values (none if no lane hit).
/// `any` and `one`: the packet's lane_classes, for a caller that has them already.
template <int K, class RayHit>
inline void refine_lanes(const SceneGeometry& scene, const RayLanes<K>& r, const RayHit& packet, LaneHits<K>& h,
                         bool any, bool one) {
  static_assert(K % 4 == 0, "the lane refinement takes lanes four at a time");
  const LaneKernels& kernels = selected_lane_kernels();
  if (!any) return;   // a packet of misses (sky): nothing to refine
  const double *dx = r.dx(), *dy = r.dy(), *dz = r.dz();
  if (one) {
    // Every lane on one triangle (neighbouring rays, the common case): its frame is read once
    // instead of gathered into every lane, the same values, so the same bits.
    const double* frame = scene.triangle_frame(packet.hit.geomID[0], packet.hit.primID[0]);
    kernels.refine_one(r.data, frame, packet.ray.tfar, packet.hit.u, packet.hit.v, K, h.t, h.b1, h.b2);
    for (int k = 0; k < K; ++k) {
      h.nx[k] = frame[9], h.ny[k] = frame[10], h.nz[k] = frame[11];
      h.dn[k] = dot3(dx[k], dy[k], dz[k], h.nx[k], h.ny[k], h.nz[k]);
    }
    return;
  }
  // v0, e1, e2 of each lane's triangle, one array of K per component, in one block (one base
  // address for all the stores), and the normals: the lanes' triangle frames transposed by the
  // kernel; a miss's lane reads a frame of zeros (grazing: Embree's kept; normal 0).
  alignas(64) double tri[9 * K];
  const double* frames[K];
  for (int k = 0; k < K; ++k) {
    const unsigned g = packet.hit.geomID[k];
    frames[k] = g != RTC_INVALID_GEOMETRY_ID ? scene.triangle_frame(g, packet.hit.primID[k]) : kZeroFrame;
  }
  kernels.gather_frames(frames, K, tri, h.nx, h.ny, h.nz);
  const double *v0x = tri, *v0y = tri + K, *v0z = tri + 2 * K, *e1x = tri + 3 * K, *e1y = tri + 4 * K,
               *e1z = tri + 5 * K, *e2x = tri + 6 * K, *e2y = tri + 7 * K, *e2z = tri + 8 * K;
  const LaneInputs in{r.ox(), r.oy(), r.oz(), r.dx(), r.dy(), r.dz(), v0x, v0y, v0z, e1x, e1y, e1z, e2x, e2y, e2z,
                      packet.ray.tfar, packet.hit.u, packet.hit.v};
  kernels.refine(in, K, h.t, h.b1, h.b2);
  for (int k = 0; k < K; ++k) h.dn[k] = dot3(dx[k], dy[k], dz[k], h.nx[k], h.ny[k], h.nz[k]);
}

/// refine_lanes of a packet whose lane classes are not known yet.
template <int K, class RayHit>
inline void refine_lanes(const SceneGeometry& scene, const RayLanes<K>& r, const RayHit& packet, LaneHits<K>& h) {
  bool any, one;
  lane_classes<K>(packet.hit.geomID, packet.hit.primID, any, one);
  refine_lanes<K>(scene, r, packet, h, any, one);
}

/// n rays (n <= K) given as rows (x, y, z) of `o` and `d` into the lanes; the lanes beyond n repeat
/// the last ray. A whole packet is transposed by the lane kernel.
template <int K>
inline void rows_to_lanes(const LaneKernels& kernels, const double* o, const double* d, std::size_t n,
                          RayLanes<K>& r) {
  if (n == static_cast<std::size_t>(K)) {
    kernels.transpose_rays(o, d, K, r.data);
    return;
  }
  double* l = r.data;
  for (std::size_t k = 0; k < static_cast<std::size_t>(K); ++k) {
    const std::size_t j = 3 * std::min(k, n - 1);
    for (std::size_t c = 0; c < 3; ++c) {
      l[c * K + k] = o[j + c];
      l[(3 + c) * K + k] = d[j + c];
    }
  }
}

/// How many rays Embree traverses together as one stream (its internal stream size: a longer
/// stream is cut into streams of this many).
constexpr std::size_t kStreamRays = 32;

/// Packets 0 .. count - 1 of the array `packets` (K rays each, K Embree's native width) traversed
/// as one coherent stream (the context's flag): rtcIntersectNM traces packets of that width at a
/// stride that keeps each aligned to it in place, the packets going down the BVH together.
template <int K>
inline void intersect_stream(RTCScene scene, RTCIntersectContext* context, typename Packet<K>::RayHit* packets,
                             std::size_t count) {
  using RayHit = typename Packet<K>::RayHit;
  static_assert(sizeof(RayHit) % (K * sizeof(float)) == 0, "Embree traces a stream in place at such strides only");
  rtcIntersectNM(scene, context, reinterpret_cast<RTCRayHitN*>(packets), K, static_cast<unsigned>(count),
                 sizeof(RayHit));
}

/// One thread's stream of kStreamRays / K packets of K rays cast against a scene, as the casters of
/// rays given by rows (cast_rays, scan_edm) cast them: Embree's packets traversed as one coherent
/// stream (rtcIntersectNM: the packets go down the BVH together, bounded by one frustum, so each
/// node is fetched and tested once for up to 32 neighbouring rays, not once a packet), the rays in
/// double precision lane by lane, and their hits refined in double precision. The same hits as
/// packet by packet (the same robust traversal and triangle test), at about four fifths of the time
/// on coherent rays; rays in different octants are traversed packet by packet by Embree itself.
template <int K>
struct PacketStream {
  static constexpr std::size_t kPackets = kStreamRays / K;
  using RayHit = typename Packet<K>::RayHit;

  explicit PacketStream(const SceneGeometry& s)
      : scene(s), rtc_scene(static_cast<RTCScene>(s.embree_scene())), kernels(selected_lane_kernels()) {
    rtcInitIntersectContext(&context);
    context.flags = RTC_INTERSECT_CONTEXT_FLAG_COHERENT;
    // What Embree only reads of a ray (near, time, mask, id, flags) is set once.
    const float zero[3] = {0.0f, 0.0f, 0.0f};
    for (RayHit& p : packet)
      for (int k = 0; k < K; ++k) set_lane(p, k, zero, zero);
  }

  /// n (<= K) rays given as rows (x, y, z) of `o` and `d` made ready to traverse as packet m. A
  /// whole packet of valid rays of ordinary lengths (nearly every one) in one pass of the lane
  /// kernel; else the same steps one by one, which name a bad ray and scale extreme lengths: the
  /// rays transposed into r[m] (the lanes beyond n repeat ray n - 1), `check(r[m])` (which throws
  /// for a bad ray), normalised and rounded to single precision.
  template <class Check>
  void prepare(std::size_t m, const double* o, const double* d, std::size_t n, const Check& check) {
    RayHit& p = packet[m];
    if (n == static_cast<std::size_t>(K) && kernels.prepare_rays(o, d, K, r[m].data, p.ray.org_x, p.ray.dir_x))
      return;
    rows_to_lanes<K>(kernels, o, d, n, r[m]);
    check(r[m]);
    normalise_lanes<K>(kernels, r[m]);
    kernels.to_float(r[m].ox(), 3 * K, p.ray.org_x);
    kernels.to_float(r[m].dx(), 3 * K, p.ray.dir_x);
  }

  /// Packets 0 .. packets - 1 traversed as one stream, the first real[m] lanes of packet m, and
  /// their hits refined into h[m] (refine_lanes). A lane left out has an empty interval (far <
  /// near), which Embree skips, and stays a miss.
  void intersect(std::size_t packets, const std::size_t* real) {
    for (std::size_t m = 0; m < packets; ++m)
      for (int k = 0; k < K; ++k) {
        packet[m].ray.tfar[k] = static_cast<std::size_t>(k) < real[m] ? std::numeric_limits<float>::infinity()
                                                                      : -std::numeric_limits<float>::infinity();
        packet[m].hit.geomID[k] = RTC_INVALID_GEOMETRY_ID;   // what Embree writes: the hit
      }
    intersect_stream<K>(rtc_scene, &context, packet, packets);
    for (std::size_t m = 0; m < packets; ++m) refine_lanes<K>(scene, r[m], packet[m], h[m]);
  }

  const SceneGeometry& scene;
  RTCScene rtc_scene;
  const LaneKernels& kernels;
  RTCIntersectContext context;
  alignas(64) RayHit packet[kPackets];
  RayLanes<K> r[kPackets];
  LaneHits<K> h[kPackets]{};   // determinate before the first hit (the writers read every lane)
};

/// |cos| of the angle between a unit ray direction and a triangle's unit normal from their dot
/// product `dn` (0 for a degenerate triangle, whose normal is 0).
inline double incidence_cosine(double dn) { return std::min(1.0, std::abs(dn)); }

/// |cos| of the angle between the unit ray direction `d` and the triangle's unit normal `n`
/// (SceneGeometry::unit_normals; 0 for a degenerate triangle, whose n is 0).
inline double incidence_cosine(const Eigen::Vector3d& d, const Eigen::Vector3d& n) {
  return incidence_cosine(dot3(d.x(), d.y(), d.z(), n.x(), n.y(), n.z()));
}

/// The unit normal `n` on the side the ray comes from (normal . d <= 0); 0 for a degenerate triangle.
inline Eigen::Vector3d facing_normal(const Eigen::Vector3d& d, const Eigen::Vector3d& n) {
  return dot3(d.x(), d.y(), d.z(), n.x(), n.y(), n.z()) > 0.0 ? Eigen::Vector3d(-n) : n;
}

/// The mesh's texture coordinates (s, t) at barycentric (b1, b2) of triangle `primitive`.
inline Eigen::Vector2d texture_at(const TriangleMesh& mesh, unsigned primitive, double b1, double b2) {
  const auto tri = mesh.triangles.col(primitive);
  return (1.0 - b1 - b2) * mesh.uv.col(tri(0)) + b1 * mesh.uv.col(tri(1)) + b2 * mesh.uv.col(tri(2));
}

}  // namespace rtsceres::detail
