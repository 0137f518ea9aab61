// Depth images in 4 x 4 pixel tiles (packets of the native width, two tiles a stream), single-precision hits, nothing but depth (and ids) written.
#include "rtsceres/rendering/depth_image.hpp"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>
#include <vector>

#include <embree3/rtcore.h>

#include "rendering/ray_packets.hpp"
#include "rendering/worker_threads.hpp"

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
// Without lens distortion it is detail::PinholeRays's ray (a few multiply-adds).
struct DepthRays {
  const CameraView& camera;
  detail::PinholeRays pinhole;
  explicit DepthRays(const CameraView& c) : camera(c), pinhole(c) {}
  Eigen::Vector3d operator()(double u, double v) const {
    if (pinhole.pinhole) return pinhole.direction(u, v);
    const CameraIntrinsics& k = camera.intrinsics;
    const Eigen::Vector2d xy = k.distortion.undistort(k.normalized(u, v));
    return camera.rotation * Eigen::Vector3d(xy.x(), xy.y(), 1.0);
  }
};

// One thread's packets: what Embree only reads of a ray (origin, near, time, mask, id, flags) set
// once, then per tile the directions and what Embree writes. As many packets as Embree traverses
// as one stream (detail::kStreamRays rays: two tiles).
template <int K>
struct DepthPacket {
  static constexpr int kStream = static_cast<int>(detail::kStreamRays) / K;
  static constexpr int kPerTile = kTile * kTile / K;
  static_assert(kStream % kPerTile == 0, "a stream is whole tiles");
  static constexpr int kTilesPerStream = kStream / kPerTile;
  using RayHit = typename detail::Packet<K>::RayHit;
  alignas(64) RayHit stream[kStream];   // a tile's packets traced one by one use stream[0]
  alignas(64) int valid[K];
  explicit DepthPacket(const CameraView& camera) {
    const float origin[3] = {static_cast<float>(camera.centre.x()), static_cast<float>(camera.centre.y()),
                             static_cast<float>(camera.centre.z())};
    for (RayHit& p : stream)
      for (int k = 0; k < K; ++k) detail::set_lane(p, k, origin, origin);
  }
};

// One tile: the pixels of the kTile x kTile block at (x0, y0) that lie inside the image, in
// kTile^2 / K packets of K rays (rows of the tile, K the scene's native packet width).
template <int K>
void trace_tile(const Image& image, const DepthRays& rays, DepthPacket<K>& p, int x0, int y0, RTCScene rtc_scene,
                RTCIntersectContext& context) {
  auto& packet = p.stream[0];
  for (int q = 0; q < kTile * kTile / K; ++q) {
    for (int k = 0; k < K; ++k) {
      const int t = q * K + k, x = x0 + t % kTile, y = y0 + t / kTile;
      p.valid[k] = x < image.width && y < image.height ? -1 : 0;
      const Eigen::Vector3d d = rays(std::min(x, image.width - 1) + image.du, std::min(y, image.height - 1) + image.dv);
      packet.ray.dir_x[k] = static_cast<float>(d.x());
      packet.ray.dir_y[k] = static_cast<float>(d.y());
      packet.ray.dir_z[k] = static_cast<float>(d.z());
      packet.ray.tfar[k] = std::numeric_limits<float>::infinity();
      packet.hit.geomID[k] = RTC_INVALID_GEOMETRY_ID;
    }
    detail::Packet<K>::intersect(p.valid, rtc_scene, &context, &packet);
    for (int k = 0; k < K; ++k) {
      if (!p.valid[k]) continue;
      const int t = q * K + k;
      const std::size_t i = static_cast<std::size_t>(y0 + t / kTile) * static_cast<std::size_t>(image.width) +
                            static_cast<std::size_t>(x0 + t % kTile);
      const bool hit = packet.hit.geomID[k] != RTC_INVALID_GEOMETRY_ID;
      image.out.depth[i] = hit ? static_cast<double>(packet.ray.tfar[k]) : std::numeric_limits<double>::infinity();
      if (image.out.geometry) image.out.geometry[i] = hit ? static_cast<std::int32_t>(packet.hit.geomID[k]) : -1;
    }
  }
}

// The pinhole rays of one band of kTile rows by PinholeRays's column and row terms: the columns'
// once per image, the rows' once per band.
struct PinholeBand {
  const detail::PinholeRays& p;
  const std::vector<double>& columns;   // column_term(u + du) of every column
  double rows[4 * kTile];               // row_terms of each row of the band
  PinholeBand(const detail::PinholeRays& rays, const std::vector<double>& c, int y0, double dv)
      : p(rays), columns(c) {
    for (int r = 0; r < kTile; ++r) p.row_terms(static_cast<double>(y0 + r) + dv, rows + 4 * r);
  }
};

// `tiles` (<= kTilesPerStream) consecutive tiles from (x0, y0), all inside the image of a camera
// without lens distortion: every lane valid, the rays from the band's terms, the tiles' packets
// traversed as one coherent stream (rtcIntersectNM, as the casters of rays given by rows) and the
// outputs written without a branch. Packet q holds rows of tile q / kPerTile.
template <int K>
void trace_pinhole_tiles(const Image& image, const PinholeBand& band, DepthPacket<K>& p, int x0, int y0, int tiles,
                         RTCScene rtc_scene, RTCIntersectContext& context) {
  constexpr int kPerTile = DepthPacket<K>::kPerTile;
  const detail::PinholeRays& r = band.p;
  const int packets = tiles * kPerTile;
  // Pixel (x, y) of lane k of packet q.
  const auto pixel = [&](int q, int k, int& x, int& y) {
    const int t = (q % kPerTile) * K + k;
    x = x0 + (q / kPerTile) * kTile + t % kTile, y = y0 + t / kTile;
  };
  for (int q = 0; q < packets; ++q) {
    auto& packet = p.stream[q];
    for (int k = 0; k < K; ++k) {
      int x, y;
      pixel(q, k, x, y);
      const double* row = band.rows + 4 * (y - y0);
      const double xn = (band.columns[static_cast<std::size_t>(x)] - row[0]) * r.inv_fu;
      packet.ray.dir_x[k] = static_cast<float>(xn * r.r0.x() + row[1] + r.r2.x());
      packet.ray.dir_y[k] = static_cast<float>(xn * r.r0.y() + row[2] + r.r2.y());
      packet.ray.dir_z[k] = static_cast<float>(xn * r.r0.z() + row[3] + r.r2.z());
      packet.ray.tfar[k] = std::numeric_limits<float>::infinity();
      packet.hit.geomID[k] = RTC_INVALID_GEOMETRY_ID;
    }
  }
  detail::intersect_stream<K>(rtc_scene, &context, p.stream, static_cast<std::size_t>(packets));
  for (int q = 0; q < packets; ++q) {
    const auto& packet = p.stream[q];
    for (int k = 0; k < K; ++k) {
      int x, y;
      pixel(q, k, x, y);
      const std::size_t i = static_cast<std::size_t>(y) * static_cast<std::size_t>(image.width) + static_cast<std::size_t>(x);
      const bool hit = packet.hit.geomID[k] != RTC_INVALID_GEOMETRY_ID;
      image.out.depth[i] = hit ? static_cast<double>(packet.ray.tfar[k]) : std::numeric_limits<double>::infinity();
      if (image.out.geometry) image.out.geometry[i] = static_cast<std::int32_t>(packet.hit.geomID[k]);  // a miss: -1
    }
  }
}

template <int K>
void trace_bands_of(const Image& image, std::atomic<int>& next_band, const std::atomic<bool>& failed,
                    RTCScene rtc_scene, RTCIntersectContext& context) {
  const DepthRays rays(image.camera);
  DepthPacket<K> packet(image.camera);
  const int bands = (image.height + kTile - 1) / kTile;
  std::vector<double> columns;
  if (rays.pinhole.pinhole) {
    columns.resize(static_cast<std::size_t>(image.width));
    for (int x = 0; x < image.width; ++x) columns[static_cast<std::size_t>(x)] = rays.pinhole.column_term(static_cast<double>(x) + image.du);
  }
  for (int band; !failed && (band = next_band.fetch_add(1)) < bands;) {
    const int y0 = band * kTile;
    // The tiles of a pinhole band inside the image take the band's terms; the image's last column
    // and band of tiles, and a distorting lens, the general path.
    const int whole = rays.pinhole.pinhole && y0 + kTile <= image.height ? image.width / kTile * kTile : 0;
    if (whole > 0) {
      const PinholeBand terms(rays.pinhole, columns, y0, image.dv);
      constexpr int kRun = DepthPacket<K>::kTilesPerStream * kTile;   // pixels of a stream's tiles along the band
      for (int x0 = 0; x0 < whole; x0 += kRun)
        trace_pinhole_tiles<K>(image, terms, packet, x0, y0, std::min(kRun, whole - x0) / kTile, rtc_scene, context);
    }
    for (int x0 = whole; x0 < image.width; x0 += kTile) trace_tile<K>(image, rays, packet, x0, y0, rtc_scene, context);
  }
}

// The tiles of bands of kTile rows, bands first-come first-served.
void trace_bands(const Image& image, std::atomic<int>& next_band, const std::atomic<bool>& failed) {
  auto* rtc_scene = static_cast<RTCScene>(image.scene.embree_scene());
  RTCIntersectContext context;
  rtcInitIntersectContext(&context);
  context.flags = RTC_INTERSECT_CONTEXT_FLAG_COHERENT;
  switch (image.scene.packet_width()) {
    case 16: return trace_bands_of<16>(image, next_band, failed, rtc_scene, context);
    case 8: return trace_bands_of<8>(image, next_band, failed, rtc_scene, context);
    default: return trace_bands_of<4>(image, next_band, failed, rtc_scene, context);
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
  std::atomic<int> next_band{0};
  detail::run_on_threads(detail::thread_count(threads, count),
                         [&](const std::atomic<bool>& failed) { trace_bands(image, next_band, failed); });
}

}  // namespace rtsceres
