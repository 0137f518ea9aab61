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

#include "rendering/ray_packets.hpp"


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

// A hit refined on its triangle (rendering/ray_packets.hpp), written to ray i's entries.
void write_hit(const SceneGeometry& scene, const Eigen::Vector3d& o, const Eigen::Vector3d& d, unsigned geometry,
               unsigned primitive, float t_float, float u_float, float v_float, const RayHitBuffers& out,
               std::size_t i) {
  const TriangleMesh& mesh = scene.mesh(geometry);
  const Eigen::Vector3d n = scene.unit_normals(geometry).col(primitive);
  const detail::RefinedHit r = detail::refine_hit(mesh, o, d, primitive, t_float, u_float, v_float);
  out.distance[i] = r.distance;
  out.geometry[i] = static_cast<std::int32_t>(geometry);
  out.primitive[i] = static_cast<std::int32_t>(primitive);
  out.barycentric[2 * i] = r.b1;
  out.barycentric[2 * i + 1] = r.b2;
  out.cosine[i] = detail::incidence_cosine(d, n);
  if (out.texture) {
    if (mesh.uv.cols() == 0) {
      out.texture[2 * i] = out.texture[2 * i + 1] = std::numeric_limits<double>::quiet_NaN();
    } else {
      const Eigen::Vector2d st = detail::texture_at(mesh, primitive, r.b1, r.b2);
      out.texture[2 * i] = st.x();
      out.texture[2 * i + 1] = st.y();
    }
  }
  if (out.normal) {
    const Eigen::Vector3d facing = detail::facing_normal(d, n);
    for (int k = 0; k < 3; ++k) out.normal[3 * i + k] = facing(k);
  }
}

// The messages are built only on failure: this runs on every ray.
void require_valid_ray(const double* o, const double* d, std::size_t i) {
  if (!(std::isfinite(o[0]) && std::isfinite(o[1]) && std::isfinite(o[2])))
    throw std::invalid_argument("cast_rays: ray " + std::to_string(i) + " has a non-finite origin; pass finite values");
  if (!(std::isfinite(d[0]) && std::isfinite(d[1]) && std::isfinite(d[2])))
    throw std::invalid_argument("cast_rays: ray " + std::to_string(i) + " has a non-finite direction; pass finite values");
  if (d[0] == 0.0 && d[1] == 0.0 && d[2] == 0.0)
    throw std::invalid_argument("cast_rays: ray " + std::to_string(i) + " has a zero direction; pass a non-zero vector");
}

// Consecutive rays (e.g. neighbouring pixels, coherent) go to Embree in packets of K, the width it
// traverses natively on this CPU (SceneGeometry::packet_width): a packet traverses the BVH
// together, several times faster than one ray at a time. At most kMaxPacket rays are read at once.
constexpr std::size_t kMaxPacket = 16;

// Casts rays begin .. end - 1 in packets of K; `rays(first, n, o, d)` writes n <= K rays (validated
// if `check`).
template <int K, class Rays>
void cast_range(const SceneGeometry& scene, const Rays& rays, bool check, std::size_t begin, std::size_t end,
                const RayHitBuffers& out) {
  using P = detail::Packet<K>;
  constexpr std::size_t kK = K;
  auto* rtc_scene = static_cast<RTCScene>(scene.embree_scene());
  RTCIntersectContext context;
  rtcInitIntersectContext(&context);
  context.flags = RTC_INTERSECT_CONTEXT_FLAG_COHERENT;
  alignas(64) typename P::RayHit packet;
  alignas(64) int valid[K];
  double origins[3 * K], directions[3 * K];
  Eigen::Vector3d o[K], d[K];
  // What Embree only reads of a ray (near, time, mask, id, flags) is set once.
  const float zero[3] = {0.0f, 0.0f, 0.0f};
  for (int k = 0; k < K; ++k) detail::set_lane(packet, k, zero, zero);
  for (std::size_t first = begin; first < end; first += kK) {
    const std::size_t n = std::min(kK, end - first);
    rays(first, n, origins, directions);
    if (check)
      for (std::size_t k = 0; k < n; ++k) require_valid_ray(origins + 3 * k, directions + 3 * k, first + k);
    // The lengths first, for all lanes at once (no dependency between them: the square roots and
    // divisions overlap), then one multiplication per component.
    double inv_norm[K];
    for (std::size_t k = 0; k < kK; ++k) inv_norm[k] = detail::inverse_length(directions + 3 * std::min(k, n - 1));
    for (std::size_t k = 0; k < kK; ++k) {
      valid[k] = k < n ? -1 : 0;
      const std::size_t j = std::min(k, n - 1);
      o[k] = Eigen::Vector3d(origins[3 * j], origins[3 * j + 1], origins[3 * j + 2]);
      d[k] = detail::unit_direction(directions + 3 * j, inv_norm[k]);
      packet.ray.org_x[k] = static_cast<float>(o[k].x());
      packet.ray.org_y[k] = static_cast<float>(o[k].y());
      packet.ray.org_z[k] = static_cast<float>(o[k].z());
      packet.ray.dir_x[k] = static_cast<float>(d[k].x());
      packet.ray.dir_y[k] = static_cast<float>(d[k].y());
      packet.ray.dir_z[k] = static_cast<float>(d[k].z());
      packet.ray.tfar[k] = std::numeric_limits<float>::infinity();   // what Embree writes: the hit
      packet.hit.geomID[k] = kInvalid;
    }
    P::intersect(valid, rtc_scene, &context, &packet);
    for (std::size_t k = 0; k < n; ++k) {
      const std::size_t i = first + k;
      const unsigned g = packet.hit.geomID[k];
      if (g == kInvalid)
        write_miss(out, i);
      else
        write_hit(scene, o[k], d[k], g, packet.hit.primID[k], packet.ray.tfar[k], packet.hit.u[k],
                  packet.hit.v[k], out, i);
    }
  }
}

template <class Rays>
void cast_range_native(const SceneGeometry& scene, const Rays& rays, bool check, std::size_t begin, std::size_t end,
                       const RayHitBuffers& out) {
  switch (scene.packet_width()) {
    case 16: return cast_range<16>(scene, rays, check, begin, end, out);
    case 8: return cast_range<8>(scene, rays, check, begin, end, out);
    default: return cast_range<4>(scene, rays, check, begin, end, out);
  }
}

// Blocks of rays handed out to the threads as they finish (parts of an image differ in cost: sky
// is cheap, terrain is not). A multiple of every packet width.
constexpr std::size_t kBlock = 256 * kMaxPacket;

template <class Rays>
void cast_parallel(const SceneGeometry& scene, const Rays& rays, bool check, std::size_t count,
                   const RayHitBuffers& out, int threads) {
  unsigned n_threads = threads > 0 ? static_cast<unsigned>(threads)
                                   : std::max(1u, std::thread::hardware_concurrency());
  // Below ~16k rays per thread, starting threads costs more than it saves.
  n_threads = static_cast<unsigned>(std::min<std::size_t>(n_threads, std::max<std::size_t>(1, count / 16384)));
  if (n_threads <= 1) {
    cast_range_native(scene, rays, check, 0, count, out);
    return;
  }
  std::atomic<std::size_t> next{0};
  std::atomic<bool> failed{false};
  std::vector<std::exception_ptr> errors(n_threads);
  auto work = [&](unsigned t) {
    try {
      for (std::size_t begin; !failed && (begin = next.fetch_add(kBlock)) < count;)
        cast_range_native(scene, rays, check, begin, std::min(count, begin + kBlock), out);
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

// Reads rays straight from caller arrays (count x 3 each).
struct ArrayRays {
  const double* origins;
  const double* directions;
  void operator()(std::size_t first, std::size_t n, double* o, double* d) const {
    // An inlined loop: a library copy call per packet costs more than these few doubles.
    const double* os = origins + 3 * first;
    const double* ds = directions + 3 * first;
    for (std::size_t k = 0; k < 3 * n; ++k) {
      o[k] = os[k];
      d[k] = ds[k];
    }
  }
};

}  // namespace

void cast_rays(const SceneGeometry& scene, const double* origins, const double* directions,
               std::size_t count, const RayHitBuffers& out, int threads) {
  // Every ray is checked before any is cast: a bad ray leaves the buffers untouched.
  for (std::size_t i = 0; i < count; ++i) require_valid_ray(origins + 3 * i, directions + 3 * i, i);
  cast_parallel(scene, ArrayRays{origins, directions}, false, count, out, threads);
}

void cast_rays_checked(const SceneGeometry& scene, const double* origins, const double* directions,
                       std::size_t count, const RayHitBuffers& out, int threads) {
  cast_parallel(scene, ArrayRays{origins, directions}, true, count, out, threads);
}

void cast_generated_rays(const SceneGeometry& scene, std::size_t count, const RayGenerator& rays,
                         const RayHitBuffers& out, int threads) {
  cast_parallel(scene, rays, true, count, out, threads);
}

}  // namespace rtsceres
