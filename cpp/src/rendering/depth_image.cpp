// Depth images in 4 x 4 pixel tiles (packets of the native width), single-precision hits, nothing but depth (and ids) written.
#include "rtsceres/rendering/depth_image.hpp"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <exception>
#include <limits>
#include <stdexcept>
#include <string>
#include <thread>
#include <vector>

#include <embree3/rtcore.h>

#include "rendering/ray_packets.hpp"

namespace rtsceres {
namespace {

constexpr int kTile = 4;  // a tile is a kTile x kTile block of pixels, traced in packets of its rows

struct Image {
  const SceneGeometry& scene;
  const CameraView& camera;
  int width, height;
  double du, dv;
  const DepthBuffers& out;
};

// The view ray of pixel (u, v) in the reference frame, scaled to unit length along the principal
// axis: (x, y, 1) in the camera frame, (x, y) = undistort(K^-1 [u, v, 1]) as in
// CameraIntrinsics::ray but without its normalisation. Embree measures hit distances in
// multiples of the direction's length, so the hit distance of this ray is the pixel's depth.
Eigen::Vector3d depth_ray(const CameraView& camera, double inv_fu, double inv_fv, double u, double v) {
  const CameraIntrinsics& k = camera.intrinsics;
  Eigen::Vector2d xy;
  if (k.distortion.is_zero()) {
    const double y = (v - k.cv) * inv_fv;
    xy = {(u - k.cu - k.skew * y) * inv_fu, y};
  } else {
    xy = k.distortion.undistort(k.normalized(u, v));
  }
  return camera.rotation * Eigen::Vector3d(xy.x(), xy.y(), 1.0);
}

// One tile: the pixels of the kTile x kTile block at (x0, y0) that lie inside the image, in
// kTile^2 / K packets of K rays (rows of the tile, K the scene's native packet width).
template <int K>
void trace_tile(const Image& image, int x0, int y0, RTCScene rtc_scene, RTCIntersectContext& context) {
  using P = detail::Packet<K>;
  alignas(64) typename P::RayHit packet;
  alignas(64) int valid[K];
  const float origin[3] = {static_cast<float>(image.camera.centre.x()), static_cast<float>(image.camera.centre.y()),
                           static_cast<float>(image.camera.centre.z())};
  const double inv_fu = 1.0 / image.camera.intrinsics.fu, inv_fv = 1.0 / image.camera.intrinsics.fv;
  for (int q = 0; q < kTile * kTile / K; ++q) {
    for (int k = 0; k < K; ++k) {
      const int t = q * K + k, x = x0 + t % kTile, y = y0 + t / kTile;
      valid[k] = x < image.width && y < image.height ? -1 : 0;
      const Eigen::Vector3d d = depth_ray(image.camera, inv_fu, inv_fv, std::min(x, image.width - 1) + image.du,
                                          std::min(y, image.height - 1) + image.dv);
      const float df[3] = {static_cast<float>(d.x()), static_cast<float>(d.y()), static_cast<float>(d.z())};
      detail::set_lane(packet, k, origin, df);
    }
    P::intersect(valid, rtc_scene, &context, &packet);
    for (int k = 0; k < K; ++k) {
      if (!valid[k]) continue;
      const int t = q * K + k;
      const std::size_t i = static_cast<std::size_t>(y0 + t / kTile) * static_cast<std::size_t>(image.width) +
                            static_cast<std::size_t>(x0 + t % kTile);
      const bool hit = packet.hit.geomID[k] != RTC_INVALID_GEOMETRY_ID;
      image.out.depth[i] = hit ? static_cast<double>(packet.ray.tfar[k]) : std::numeric_limits<double>::infinity();
      if (image.out.geometry) image.out.geometry[i] = hit ? static_cast<std::int32_t>(packet.hit.geomID[k]) : -1;
    }
  }
}

// The tiles of bands of kTile rows, bands first-come first-served.
void trace_bands(const Image& image, std::atomic<int>& next_band, const std::atomic<bool>& failed) {
  auto* rtc_scene = static_cast<RTCScene>(image.scene.embree_scene());
  RTCIntersectContext context;
  rtcInitIntersectContext(&context);
  context.flags = RTC_INTERSECT_CONTEXT_FLAG_COHERENT;
  const int bands = (image.height + kTile - 1) / kTile;
  const int width = image.scene.packet_width();
  for (int band; !failed && (band = next_band.fetch_add(1)) < bands;)
    for (int x0 = 0; x0 < image.width; x0 += kTile) {
      if (width == 16)
        trace_tile<16>(image, x0, band * kTile, rtc_scene, context);
      else if (width == 8)
        trace_tile<8>(image, x0, band * kTile, rtc_scene, context);
      else
        trace_tile<4>(image, x0, band * kTile, rtc_scene, context);
    }
}

}  // namespace

void render_depth(const SceneGeometry& scene, const CameraView& camera, int width, int height, double du, double dv,
                  const DepthBuffers& out, int threads) {
  if (width < 0 || height < 0)
    throw std::invalid_argument("render_depth: the image size must be >= 0 pixels, got " + std::to_string(width) +
                                " x " + std::to_string(height));
  if (!(std::isfinite(du) && std::isfinite(dv)))
    throw std::invalid_argument("render_depth: the sub-pixel offset must be finite");
  const Image image{scene, camera, width, height, du, dv, out};
  const std::size_t count = static_cast<std::size_t>(width) * static_cast<std::size_t>(height);
  unsigned n_threads = threads > 0 ? static_cast<unsigned>(threads) : std::max(1u, std::thread::hardware_concurrency());
  // Below ~16k pixels per thread, starting threads costs more than it saves.
  n_threads = static_cast<unsigned>(std::min<std::size_t>(n_threads, std::max<std::size_t>(1, count / 16384)));
  std::atomic<int> next_band{0};
  std::atomic<bool> failed{false};
  std::vector<std::exception_ptr> errors(n_threads);
  auto work = [&](unsigned t) {
    try {
      trace_bands(image, next_band, failed);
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

}  // namespace rtsceres
