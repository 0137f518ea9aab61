// Grey images: bands of 4 rows traced in 4 x 4 pixel tiles (packets of the native width), the
// shading's inputs written into per-thread band buffers, accumulate_grey shading each band.
#include "rtsceres/rendering/image_render.hpp"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>

#include <embree3/rtcore.h>

#include "rendering/ray_packets.hpp"
#include "rendering/worker_threads.hpp"

namespace rtsceres {
namespace {

constexpr int kTile = 4;  // a tile is kTile x kTile pixels, a band kTile rows
constexpr double kInf = std::numeric_limits<double>::infinity();

// What the shading reads of each hit of a band (null where no surface or light needs it).
struct Needs {
  bool texture = false, normal = false, cosine = false, distance = false;
};

// One thread's buffers for a band of kTile rows, laid out as the band's pixels in the image.
struct Band {
  std::vector<std::int32_t> hit;
  std::vector<double> texture, normal, cosine, distance;
  Band(std::size_t n, const Needs& needs) : hit(n) {
    if (needs.texture) texture.resize(2 * n);
    if (needs.normal) normal.resize(3 * n);
    if (needs.cosine) cosine.resize(n);
    if (needs.distance) distance.resize(n);
  }
  HitBuffers view() const {
    return {hit.data(), texture.empty() ? nullptr : texture.data(), normal.empty() ? nullptr : normal.data(),
            cosine.empty() ? nullptr : cosine.data(), distance.empty() ? nullptr : distance.data()};
  }
};

struct Job {
  const SceneGeometry& scene;
  const CameraView& camera;
  int width, height;
  Needs needs;
  const GreyImageBuffers& out;
};

// One pass over the band of rows y0 .. y1 - 1 at sub-pixel offset (du, dv): every pixel's first
// hit into `band`; `centre`: the pixel-centre pass, hits refined in double precision and the
// distance, depth and hit of out written too.
template <int K>
void trace_band(const Job& job, Band& band, int y0, int y1, double du, double dv, bool centre, RTCScene rtc_scene,
                RTCIntersectContext& context) {
  using P = detail::Packet<K>;
  static_assert(kTile * kTile % K == 0, "a tile is a whole number of packets");
  const CameraView& camera = job.camera;
  const detail::PinholeRays rays(camera);
  const int w = job.width;
  const float origin[3] = {static_cast<float>(camera.centre.x()), static_cast<float>(camera.centre.y()),
                           static_cast<float>(camera.centre.z())};
  const bool write_centre = centre && (job.out.distance || job.out.depth || job.out.hit);
  alignas(64) typename P::RayHit packet;
  alignas(64) int valid[K];
  double axial[K];
  detail::RayLanes<K> lanes;   // the rays in double precision: normalised, traversed, refined
  detail::LaneHits<K> refined{};
  const detail::LaneKernels& kernels = detail::selected_lane_kernels();
  for (int k = 0; k < K; ++k) {
    lanes.ox()[k] = camera.centre.x();
    lanes.oy()[k] = camera.centre.y();
    lanes.oz()[k] = camera.centre.z();
  }
  // What Embree only reads of a ray (origin, near, time, mask, id, flags) is set once.
  for (int k = 0; k < K; ++k) detail::set_lane(packet, k, origin, origin);
  for (int x0 = 0; x0 < w; x0 += kTile) {
    // A tile inside the image (all but the last column and band of tiles) has every lane valid.
    const bool whole = x0 + kTile <= w && y0 + kTile <= y1;
    for (int q = 0; q < kTile * kTile / K; ++q) {
      for (int k = 0; k < K; ++k) {
        const int t = q * K + k, x = x0 + t % kTile, y = y0 + t / kTile;
        valid[k] = whole || (x < w && y < y1) ? -1 : 0;
        // A lane beyond the image repeats the last pixel's ray (then masked off).
        const double u = static_cast<double>(whole ? x : std::min(x, w - 1)) + du,
                     v = static_cast<double>(whole ? y : std::min(y, y1 - 1)) + dv;
        // The rays of cast_pixel_rays by its own operations (the same bits: the pixel centres agree
        // with cast_camera's to the bit on the same triangle), normalised below, all lanes at once.
        Eigen::Vector3d d;
        if (rays.pinhole) {
          d = rays.direction(u, v);
        } else {
          const Eigen::Vector3d local = camera.intrinsics.ray(u, v);
          d = camera.rotation * local;
          axial[k] = local.z();
        }
        lanes.dx()[k] = d.x(), lanes.dy()[k] = d.y(), lanes.dz()[k] = d.z();
        packet.ray.tfar[k] = std::numeric_limits<float>::infinity();   // what Embree writes: the hit
        packet.hit.geomID[k] = RTC_INVALID_GEOMETRY_ID;
      }
      // A pinhole ray's 1 / |d| is the z of (x, y, 1) normalised: its axial cosine.
      double inverse_lengths[K];
      detail::normalise_lanes<K>(kernels, lanes, rays.pinhole ? inverse_lengths : nullptr);
      if (rays.pinhole)
        for (int k = 0; k < K; ++k) axial[k] = inverse_lengths[k];
      kernels.to_float(lanes.dx(), 3 * K, packet.ray.dir_x);   // the origins, the camera's centre, are set once above
      P::intersect(valid, rtc_scene, &context, &packet);
      if (centre) detail::refine_lanes<K>(job.scene, lanes, packet, refined);
      for (int k = 0; k < K; ++k) {
        if (!valid[k]) continue;
        const int t = q * K + k, x = x0 + t % kTile, y = y0 + t / kTile;
        const std::size_t b = static_cast<std::size_t>(y - y0) * static_cast<std::size_t>(w) + static_cast<std::size_t>(x);
        const std::size_t i = static_cast<std::size_t>(y) * static_cast<std::size_t>(w) + static_cast<std::size_t>(x);
        const unsigned g = packet.hit.geomID[k];
        if (g == RTC_INVALID_GEOMETRY_ID) {
          band.hit[b] = -1;   // the shading reads nothing else of a miss
          if (write_centre) {
            if (job.out.distance) job.out.distance[i] = kInf;
            if (job.out.depth) job.out.depth[i] = kInf;
            if (job.out.hit) job.out.hit[i] = -1;
          }
          continue;
        }
        const TriangleMesh& mesh = job.scene.mesh(g);
        const unsigned primitive = packet.hit.primID[k];
        double distance, b1, b2;
        if (centre) {
          distance = refined.t[k], b1 = refined.b1[k], b2 = refined.b2[k];
        } else {
          distance = packet.ray.tfar[k], b1 = packet.hit.u[k], b2 = packet.hit.v[k];
        }
        band.hit[b] = static_cast<std::int32_t>(g);
        if (job.needs.texture) {
          if (mesh.uv.cols() == 0) {
            band.texture[2 * b] = band.texture[2 * b + 1] = std::numeric_limits<double>::quiet_NaN();
          } else {
            const Eigen::Vector2d st = detail::texture_at(mesh, primitive, b1, b2);
            band.texture[2 * b] = st.x();
            band.texture[2 * b + 1] = st.y();
          }
        }
        if (job.needs.normal || job.needs.cosine) {
          const double* f = job.scene.triangle_frame(g, primitive);
          const Eigen::Vector3d n(f[9], f[10], f[11]), d(lanes.dx()[k], lanes.dy()[k], lanes.dz()[k]);
          if (job.needs.normal) {
            const Eigen::Vector3d facing = detail::facing_normal(d, n);
            for (int c = 0; c < 3; ++c) band.normal[3 * b + c] = facing(c);
          }
          if (job.needs.cosine) band.cosine[b] = detail::incidence_cosine(d, n);
        }
        if (job.needs.distance) band.distance[b] = distance;
        if (write_centre) {
          if (job.out.distance) job.out.distance[i] = distance;
          if (job.out.depth) job.out.depth[i] = distance * axial[k];
          if (job.out.hit) job.out.hit[i] = static_cast<std::int32_t>(g);
        }
      }
    }
  }
}

void trace_band_native(const Job& job, Band& band, int y0, int y1, double du, double dv, bool centre,
                       RTCScene rtc_scene, RTCIntersectContext& context) {
  switch (job.scene.packet_width()) {
    case 16: return trace_band<16>(job, band, y0, y1, du, dv, centre, rtc_scene, context);
    case 8: return trace_band<8>(job, band, y0, y1, du, dv, centre, rtc_scene, context);
    default: return trace_band<4>(job, band, y0, y1, du, dv, centre, rtc_scene, context);
  }
}

}  // namespace

void render_grey(const SceneGeometry& scene, const CameraView& camera, int width, int height, const double* offsets,
                 std::size_t samples, const std::vector<SurfaceShading>& surfaces, double background,
                 const LightingTerms* lighting, double scale, const GreyImageBuffers& out, int threads) {
  if (width < 0 || height < 0)
    throw std::invalid_argument("render_grey: the image size must be >= 0 pixels, got " + std::to_string(width) +
                                " x " + std::to_string(height));
  for (std::size_t s = 0; s < 2 * samples; ++s)
    if (!std::isfinite(offsets[s])) throw std::invalid_argument("render_grey: the sub-pixel offsets must be finite");
  if (surfaces.size() != scene.mesh_count())
    throw std::invalid_argument("render_grey: " + std::to_string(surfaces.size()) + " surfaces for " +
                                std::to_string(scene.mesh_count()) + " meshes; give one per mesh");
  if (out.image == nullptr) throw std::invalid_argument("render_grey: no image buffer");
  Needs needs;
  for (const SurfaceShading& s : surfaces) needs.texture = needs.texture || s.kind != SurfaceShading::Kind::uniform;
  if (lighting) {
    needs.normal = lighting->sun > 0.0;
    needs.cosine = lighting->headlight > 0.0;
    needs.distance = lighting->headlight > 0.0 && lighting->headlight_distance > 0.0;
  }
  const Job job{scene, camera, width, height, needs, out};
  const bool centre_outputs = out.distance || out.depth || out.hit;
  const auto w = static_cast<std::size_t>(width);
  const std::size_t count = w * static_cast<std::size_t>(height);
  std::atomic<int> next_band{0};
  const int bands = (height + kTile - 1) / kTile;
  detail::run_on_threads(detail::thread_count(threads, count), [&](const std::atomic<bool>& failed) {
    auto* rtc_scene = static_cast<RTCScene>(scene.embree_scene());
    RTCIntersectContext context;
    rtcInitIntersectContext(&context);
    context.flags = RTC_INTERSECT_CONTEXT_FLAG_COHERENT;
    Band band(kTile * w, needs);
    for (int b; !failed && (b = next_band.fetch_add(1)) < bands;) {
      const int y0 = b * kTile, y1 = std::min(height, y0 + kTile);
      const std::size_t n = static_cast<std::size_t>(y1 - y0) * w;
      double* image = out.image + static_cast<std::size_t>(y0) * w;
      std::fill(image, image + n, 0.0);
      bool centre_done = false;
      for (std::size_t s = 0; s < samples; ++s) {
        const double du = offsets[2 * s], dv = offsets[2 * s + 1];
        const bool centre = du == 0.0 && dv == 0.0 && !centre_done;
        trace_band_native(job, band, y0, y1, du, dv, centre, rtc_scene, context);
        centre_done = centre_done || centre;
        accumulate_grey(surfaces, background, lighting, band.view(), n, image);
      }
      if (centre_outputs && !centre_done) trace_band_native(job, band, y0, y1, 0.0, 0.0, true, rtc_scene, context);
      // As the numpy render: the sum times exposure / samples, then clipped.
      for (std::size_t p = 0; p < n; ++p) image[p] = std::min(std::max(image[p] * scale, 0.0), 1.0);
    }
  });
}

}  // namespace rtsceres
