// First hits of rays: Embree traversal (single precision), double-precision refinement.
#include "rtsceres/rendering/ray_caster.hpp"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>

#include <Eigen/Geometry>
#include <embree3/rtcore.h>

#include "rendering/ray_packets.hpp"
#include "rendering/worker_threads.hpp"


namespace rtsceres {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();
constexpr unsigned kInvalid = RTC_INVALID_GEOMETRY_ID;

// The messages are built only on failure: this runs on every ray.
void require_valid_ray(const double* o, const double* d, std::size_t i) {
  if (!(std::isfinite(o[0]) && std::isfinite(o[1]) && std::isfinite(o[2])))
    throw std::invalid_argument("cast_rays: ray " + std::to_string(i) + " has a non-finite origin; pass finite values");
  if (!(std::isfinite(d[0]) && std::isfinite(d[1]) && std::isfinite(d[2])))
    throw std::invalid_argument("cast_rays: ray " + std::to_string(i) + " has a non-finite direction; pass finite values");
  if (d[0] == 0.0 && d[1] == 0.0 && d[2] == 0.0)
    throw std::invalid_argument("cast_rays: ray " + std::to_string(i) + " has a zero direction; pass a non-zero vector");
}

// Reads rays straight from caller arrays (count x 3 each).
struct ArrayRays {
  const double* origins;
  const double* directions;
};

// The rows (x, y, z) of rays first .. first + n - 1: the caller's arrays themselves (each value
// read once per use), or those a generator writes into `o` and `d` (3 K doubles each).
inline void ray_rows(const ArrayRays& rays, std::size_t first, std::size_t, double*, double*, const double*& origins,
                     const double*& directions) {
  origins = rays.origins + 3 * first;
  directions = rays.directions + 3 * first;
}
template <class Rays>
void ray_rows(const Rays& rays, std::size_t first, std::size_t n, double* o, double* d, const double*& origins,
              const double*& directions) {
  rays(first, n, o, d);
  origins = o;
  directions = d;
}

// Throws for the first of the n lanes that is not a valid ray (require_valid_ray's message), if
// any: one pass of the lane kernel over all lanes (those beyond n repeat ray n - 1), the messages
// only on failure.
template <int K>
void require_valid_lanes(const detail::LaneKernels& kernels, const detail::RayLanes<K>& r, std::size_t first,
                         std::size_t n) {
  if (kernels.valid(r.data, K)) return;
  for (std::size_t k = 0; k < n; ++k) {
    const double o[3] = {r.ox()[k], r.oy()[k], r.oz()[k]}, d[3] = {r.dx()[k], r.dy()[k], r.dz()[k]};
    require_valid_ray(o, d, first + k);
  }
}

// Rays first .. first + n - 1 of a packet written out from its lanes: hits and misses by the
// lane kernel (branch-free), then the optional texture coordinates and normals, lane by lane.
template <int K, class RayHit>
void write_lanes(const detail::LaneKernels& kernels, const SceneGeometry& scene, const RayHit& packet,
                 const detail::LaneHits<K>& h, std::size_t first, std::size_t n, const RayHitBuffers& out) {
  kernels.write_hits({packet.hit.geomID, packet.hit.primID, h.t, h.b1, h.b2, h.dn}, n,
                     {out.distance + first, out.geometry + first, out.primitive + first, out.barycentric + 2 * first,
                      out.cosine + first});
  if (!out.texture && !out.normal) return;
  for (std::size_t k = 0; k < n; ++k) {
    const std::size_t i = first + k;
    const unsigned g = packet.hit.geomID[k];
    if (g == kInvalid) {
      if (out.texture) out.texture[2 * i] = out.texture[2 * i + 1] = std::numeric_limits<double>::quiet_NaN();
      if (out.normal) out.normal[3 * i] = out.normal[3 * i + 1] = out.normal[3 * i + 2] = 0.0;
      continue;
    }
    if (out.texture) {
      const TriangleMesh& mesh = scene.mesh(g);
      if (mesh.uv.cols() == 0) {
        out.texture[2 * i] = out.texture[2 * i + 1] = std::numeric_limits<double>::quiet_NaN();
      } else {
        const Eigen::Vector2d st = detail::texture_at(mesh, packet.hit.primID[k], h.b1[k], h.b2[k]);
        out.texture[2 * i] = st.x();
        out.texture[2 * i + 1] = st.y();
      }
    }
    if (out.normal) {
      const double sign = h.dn[k] > 0.0 ? -1.0 : 1.0;   // the side the ray comes from (facing_normal)
      out.normal[3 * i] = sign * h.nx[k];
      out.normal[3 * i + 1] = sign * h.ny[k];
      out.normal[3 * i + 2] = sign * h.nz[k];
    }
  }
}

// Consecutive rays (e.g. neighbouring pixels, coherent) go to Embree in packets of K, the width it
// traverses natively on this CPU (SceneGeometry::packet_width), streams of them at a time
// (PacketStream): the packets of a stream traverse the BVH together, several times faster than
// one ray at a time. The rays are held in double precision lane by lane (RayLanes), so that their
// checks, normalisation and the refinement of the hits vectorise across the packet.
constexpr std::size_t kMaxPacket = 16;

// Casts rays begin .. end - 1 in streams of packets of K (validated if `check`).
template <int K, class Rays>
void cast_range(const SceneGeometry& scene, const Rays& rays, bool check, std::size_t begin, std::size_t end,
                const RayHitBuffers& out) {
  constexpr std::size_t kK = K;
  detail::PacketStream<K> stream(scene);
  double rows_o[3 * K], rows_d[3 * K];
  std::size_t real[detail::PacketStream<K>::kPackets];
  for (std::size_t start = begin; start < end; start += detail::kStreamRays) {
    const std::size_t packets = (std::min(detail::kStreamRays, end - start) + kK - 1) / kK;
    for (std::size_t m = 0; m < packets; ++m) {
      const std::size_t first = start + m * kK, n = real[m] = std::min(kK, end - first);
      const double *o, *d;
      ray_rows(rays, first, n, rows_o, rows_d, o, d);
      stream.prepare(m, o, d, n, [&](const detail::RayLanes<K>& r) {
        if (check) require_valid_lanes<K>(stream.kernels, r, first, n);
      });
    }
    stream.intersect(packets, real);
    for (std::size_t m = 0; m < packets; ++m)
      write_lanes<K>(stream.kernels, scene, stream.packet[m], stream.h[m], start + m * kK, real[m], out);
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
// is cheap, terrain is not). A multiple of every packet width and of the stream.
constexpr std::size_t kBlock = 256 * kMaxPacket;

template <class Rays>
void cast_parallel(const SceneGeometry& scene, const Rays& rays, bool check, std::size_t count,
                   const RayHitBuffers& out, int threads) {
  const unsigned n_threads = detail::thread_count(threads, count);
  if (n_threads <= 1) {
    cast_range_native(scene, rays, check, 0, count, out);
    return;
  }
  std::atomic<std::size_t> next{0};
  detail::run_on_threads(n_threads, [&](const std::atomic<bool>& failed) {
    for (std::size_t begin; !failed && (begin = next.fetch_add(kBlock)) < count;)
      cast_range_native(scene, rays, check, begin, std::min(count, begin + kBlock), out);
  });
}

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
