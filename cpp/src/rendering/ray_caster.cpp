// First hits of rays: Embree traversal (single precision), double-precision refinement.
#include "rtsceres/rendering/ray_caster.hpp"

#include <algorithm>
#include <atomic>
#include <exception>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>
#include <thread>
#include <vector>

#include <Eigen/Geometry>
#include <embree3/rtcore.h>


namespace rtsceres {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();
constexpr unsigned kInvalid = RTC_INVALID_GEOMETRY_ID;

void write_miss(const RayHitBuffers& out, std::size_t i) {
  out.distance[i] = kInf;
  out.geometry[i] = -1;
  out.primitive[i] = -1;
  out.barycentric[2 * i] = out.barycentric[2 * i + 1] = 0.0;
  out.cosine[i] = 0.0;
  if (out.texture) out.texture[2 * i] = out.texture[2 * i + 1] = std::numeric_limits<double>::quiet_NaN();
  if (out.normal) out.normal[3 * i] = out.normal[3 * i + 1] = out.normal[3 * i + 2] = 0.0;
}

// The optional outputs of a hit: texture coordinates at (b1, b2) and the normal facing the ray.
void write_surface(const TriangleMesh& mesh, const Eigen::Vector3d& d, const Eigen::Vector3d& n, double n_norm,
                   unsigned primitive, const RayHitBuffers& out, std::size_t i) {
  const double b1 = out.barycentric[2 * i], b2 = out.barycentric[2 * i + 1];
  if (out.texture) {
    if (mesh.uv.cols() == 0) {
      out.texture[2 * i] = out.texture[2 * i + 1] = std::numeric_limits<double>::quiet_NaN();
    } else {
      const auto tri = mesh.triangles.col(primitive);
      const Eigen::Vector2d st =
          (1.0 - b1 - b2) * mesh.uv.col(tri(0)) + b1 * mesh.uv.col(tri(1)) + b2 * mesh.uv.col(tri(2));
      out.texture[2 * i] = st.x();
      out.texture[2 * i + 1] = st.y();
    }
  }
  if (out.normal) {
    const Eigen::Vector3d facing = n_norm > 0.0 ? Eigen::Vector3d((d.dot(n) > 0.0 ? -n : n) / n_norm)
                                                : Eigen::Vector3d::Zero();
    for (int k = 0; k < 3; ++k) out.normal[3 * i + k] = facing(k);
  }
}

// Moller-Trumbore on the triangle Embree found, in double precision. Embree decided that the ray
// hits this triangle; only its parameters are recomputed, without the inside test (a hit within
// single-precision round-off of an edge stays on this triangle's plane).
void refine(const SceneGeometry& scene, const Eigen::Vector3d& o, const Eigen::Vector3d& d,
            unsigned geometry, unsigned primitive, float t_float, float u_float, float v_float,
            const RayHitBuffers& out, std::size_t i) {
  const TriangleMesh& mesh = scene.mesh(geometry);
  const auto tri = mesh.triangles.col(primitive);
  const Eigen::Vector3d v0 = mesh.vertices.col(tri(0));
  const Eigen::Vector3d e1 = mesh.vertices.col(tri(1)) - v0;
  const Eigen::Vector3d e2 = mesh.vertices.col(tri(2)) - v0;
  const Eigen::Vector3d p = d.cross(e2);
  const double det = p.dot(e1);
  const Eigen::Vector3d n = e1.cross(e2);
  const double n_norm = n.norm();
  out.geometry[i] = static_cast<std::int32_t>(geometry);
  out.primitive[i] = static_cast<std::int32_t>(primitive);
  out.cosine[i] = n_norm > 0.0 ? std::min(1.0, std::abs(d.dot(n)) / n_norm) : 0.0;
  // A ray grazing the plane (det ~ 0 relative to |e1||e2|) has no better double answer. The test
  // compares squares: |det| > 1e-14 |e1| |e2| without the two square roots.
  if (!(det * det > 1e-28 * e1.squaredNorm() * e2.squaredNorm())) {
    out.distance[i] = t_float;
    out.barycentric[2 * i] = u_float;
    out.barycentric[2 * i + 1] = v_float;
  } else {
    const Eigen::Vector3d s = o - v0;
    const Eigen::Vector3d q = s.cross(e1);
    const double inv_det = 1.0 / det;
    out.distance[i] = std::max(0.0, q.dot(e2) * inv_det);
    out.barycentric[2 * i] = p.dot(s) * inv_det;
    out.barycentric[2 * i + 1] = q.dot(d) * inv_det;
  }
  if (out.texture || out.normal) write_surface(mesh, d, n, n_norm, primitive, out, i);
}

// Rays go to Embree in packets of 16 (consecutive rays, e.g. neighbouring pixels, are coherent:
// a packet traverses the BVH together, several times faster than one ray at a time).
constexpr std::size_t kPacket = 16;

// The messages are built only on failure: this runs on every ray.
void require_valid_ray(const double* o, const double* d, std::size_t i) {
  if (!(std::isfinite(o[0]) && std::isfinite(o[1]) && std::isfinite(o[2])))
    throw std::invalid_argument("cast_rays: ray " + std::to_string(i) + " has a non-finite origin; pass finite values");
  if (!(std::isfinite(d[0]) && std::isfinite(d[1]) && std::isfinite(d[2])))
    throw std::invalid_argument("cast_rays: ray " + std::to_string(i) + " has a non-finite direction; pass finite values");
  if (d[0] == 0.0 && d[1] == 0.0 && d[2] == 0.0)
    throw std::invalid_argument("cast_rays: ray " + std::to_string(i) + " has a zero direction; pass a non-zero vector");
}

// Casts rays begin .. end - 1; `rays(first, n, o, d)` writes packet rays (validated if `check`).
template <class Rays>
void cast_range(const SceneGeometry& scene, const Rays& rays, bool check, std::size_t begin, std::size_t end,
                const RayHitBuffers& out) {
  auto* rtc_scene = static_cast<RTCScene>(scene.embree_scene());
  RTCIntersectContext context;
  rtcInitIntersectContext(&context);
  context.flags = RTC_INTERSECT_CONTEXT_FLAG_COHERENT;
  alignas(64) RTCRayHit16 packet;
  alignas(64) int valid[kPacket];
  double origins[3 * kPacket], directions[3 * kPacket];
  Eigen::Vector3d o[kPacket], d[kPacket];
  for (std::size_t first = begin; first < end; first += kPacket) {
    const std::size_t n = std::min(kPacket, end - first);
    rays(first, n, origins, directions);
    for (std::size_t k = 0; k < kPacket; ++k) {
      valid[k] = k < n ? -1 : 0;
      const std::size_t j = std::min(k, n - 1);
      if (check && k < n) require_valid_ray(origins + 3 * j, directions + 3 * j, first + j);
      o[k] = Eigen::Vector3d(origins[3 * j], origins[3 * j + 1], origins[3 * j + 2]);
      d[k] = Eigen::Vector3d(directions[3 * j], directions[3 * j + 1], directions[3 * j + 2]).normalized();
      packet.ray.org_x[k] = static_cast<float>(o[k].x());
      packet.ray.org_y[k] = static_cast<float>(o[k].y());
      packet.ray.org_z[k] = static_cast<float>(o[k].z());
      packet.ray.dir_x[k] = static_cast<float>(d[k].x());
      packet.ray.dir_y[k] = static_cast<float>(d[k].y());
      packet.ray.dir_z[k] = static_cast<float>(d[k].z());
      packet.ray.tnear[k] = 0.0f;
      packet.ray.tfar[k] = std::numeric_limits<float>::infinity();
      packet.ray.time[k] = 0.0f;
      packet.ray.mask[k] = 0xFFFFFFFFu;
      packet.ray.id[k] = static_cast<unsigned>(k);
      packet.ray.flags[k] = 0;
      packet.hit.geomID[k] = kInvalid;
      packet.hit.primID[k] = kInvalid;
      packet.hit.instID[0][k] = kInvalid;
    }
    rtcIntersect16(valid, rtc_scene, &context, &packet);
    for (std::size_t k = 0; k < n; ++k) {
      const std::size_t i = first + k;
      if (packet.hit.geomID[k] == kInvalid)
        write_miss(out, i);
      else
        refine(scene, o[k], d[k], packet.hit.geomID[k], packet.hit.primID[k], packet.ray.tfar[k],
               packet.hit.u[k], packet.hit.v[k], out, i);
    }
  }
}

// Blocks of rays handed out to the threads as they finish (parts of an image differ in cost: sky
// is cheap, terrain is not). A multiple of the packet size.
constexpr std::size_t kBlock = 64 * kPacket;

template <class Rays>
void cast_parallel(const SceneGeometry& scene, const Rays& rays, bool check, std::size_t count,
                   const RayHitBuffers& out, int threads) {
  unsigned n_threads = threads > 0 ? static_cast<unsigned>(threads)
                                   : std::max(1u, std::thread::hardware_concurrency());
  // Below ~16k rays per thread, starting threads costs more than it saves.
  n_threads = static_cast<unsigned>(std::min<std::size_t>(n_threads, std::max<std::size_t>(1, count / 16384)));
  if (n_threads <= 1) {
    cast_range(scene, rays, check, 0, count, out);
    return;
  }
  std::atomic<std::size_t> next{0};
  std::atomic<bool> failed{false};
  std::vector<std::exception_ptr> errors(n_threads);
  auto work = [&](unsigned t) {
    try {
      for (std::size_t begin; !failed && (begin = next.fetch_add(kBlock)) < count;)
        cast_range(scene, rays, check, begin, std::min(count, begin + kBlock), out);
    } catch (...) {
      errors[t] = std::current_exception();
      failed = true;
    }
  };
  std::vector<std::thread> workers;
  for (unsigned t = 1; t < n_threads; ++t) workers.emplace_back(work, t);
  work(0);
  for (auto& w : workers) w.join();
  for (const auto& e : errors)
    if (e) std::rethrow_exception(e);
}

}  // namespace

void cast_rays(const SceneGeometry& scene, const double* origins, const double* directions,
               std::size_t count, const RayHitBuffers& out, int threads) {
  // Every ray is checked before any is cast: a bad ray leaves the buffers untouched.
  for (std::size_t i = 0; i < count; ++i) require_valid_ray(origins + 3 * i, directions + 3 * i, i);
  const auto copy = [origins, directions](std::size_t first, std::size_t n, double* o, double* d) {
    std::copy(origins + 3 * first, origins + 3 * (first + n), o);
    std::copy(directions + 3 * first, directions + 3 * (first + n), d);
  };
  cast_parallel(scene, copy, false, count, out, threads);
}

void cast_generated_rays(const SceneGeometry& scene, std::size_t count, const RayGenerator& rays,
                         const RayHitBuffers& out, int threads) {
  cast_parallel(scene, rays, true, count, out, threads);
}

}  // namespace rtsceres
