// Grey images: bands of 4 rows traced in 4 x 4 pixel tiles (packets of the native width, two
// tiles a stream), the shading's inputs written into per-thread band buffers, shade_grey shading
// each band; the per-lane work of a packet done by the lane kernels (rendering/ray_lanes.hpp).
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

// One thread's buffers for a band of kTile rows, laid out as the band's pixels in the image, and
// the per-pass terms of its rays (PinholeTile's columns, padded to whole tiles, and rows).
struct Band {
  std::vector<std::int32_t> hit;
  std::vector<double> texture, normal, cosine, distance;
  std::vector<double> columns;
  double columns_du = std::numeric_limits<double>::quiet_NaN();   // the offset `columns` are of (NaN: none)
  alignas(32) double rows[4 * kTile];
  Band(std::size_t n, std::size_t width, const Needs& needs)
      : hit(n), columns((width + kTile - 1) / kTile * kTile) {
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

// What the band buffers take of a hit on each mesh's triangles: nothing, NaN texture coordinates
// (a textured surface on a mesh without uv), or the coordinates interpolated from the triangle's
// three uv pairs, gathered once per render (6 doubles a triangle: s0 t0 s1 t1 s2 t2).
struct MeshTexture {
  enum class Kind { none, nan, table } kind = Kind::none;
  std::vector<double> uv;
};

struct Job {
  const SceneGeometry& scene;
  const CameraView& camera;
  int width, height;
  Needs needs;
  const GreyImageBuffers& out;
  const std::vector<MeshTexture>& textures;
};

// The texture coordinates of a hit on triangle `primitive` of a mesh at barycentric (b1, b2):
// detail::texture_at's operations ((1 - b1 - b2) uv0 + b1 uv1 + b2 uv2, left to right).
inline void write_texture(const MeshTexture& m, unsigned primitive, double b1, double b2, double* st) {
  if (m.kind == MeshTexture::Kind::table) {
    const double* c = m.uv.data() + 6 * static_cast<std::size_t>(primitive);
    const double w0 = 1.0 - b1 - b2;
    st[0] = w0 * c[0] + b1 * c[2] + b2 * c[4];
    st[1] = w0 * c[1] + b1 * c[3] + b2 * c[5];
  } else if (m.kind == MeshTexture::Kind::nan) {
    st[0] = st[1] = std::numeric_limits<double>::quiet_NaN();
  }
}

// PinholeRays::direction's terms of a pass's columns (kept while the offset du is the same) and
// of the band's rows; a lane beyond the image repeats the last pixel's ray (then masked off).
void band_ray_terms(Band& band, const detail::PinholeRays& rays, std::size_t ws, int y0, int y1, double du,
                    double dv) {
  if (!(band.columns_du == du)) {
    for (std::size_t x = 0; x < band.columns.size(); ++x)
      band.columns[x] = rays.column_term(static_cast<double>(std::min(x, ws - 1)) + du);
    band.columns_du = du;
  }
  for (int r = 0; r < kTile; ++r) {
    rays.row_terms(static_cast<double>(std::min(y0 + r, y1 - 1)) + dv, band.rows + 4 * r);
  }
}

// The outputs a pass writes at the pixel centres (null: not asked, or not the centre pass).
struct PassOutputs {
  double* distance;
  double* depth;
  std::int32_t* hit;
};

// A packet's hits (distances t, barycentrics b1, b2) into the band buffers and the outputs: lane
// 0's pixel is b in the band and i in the image; `whole`: every lane valid, rows of kTile
// consecutive pixels written by the lane kernels; `any`: a lane hit; `one`: all on one triangle.
template <int K, class RayHit>
void store_packet(const Job& job, Band& band, const RayHit& packet, const detail::RayLanes<K>& lanes,
                  const detail::LaneHits<K>& hits, const double* axial, const int* valid, bool whole, bool any,
                  bool one, std::size_t b, std::size_t i, const PassOutputs& out) {
  const detail::LaneKernels& kernels = detail::selected_lane_kernels();
  const Needs& needs = job.needs;
  const bool lit = needs.normal || needs.cosine;
  const std::size_t ws = static_cast<std::size_t>(job.width);
  const double *t = hits.t, *b1 = hits.b1, *b2 = hits.b2;
  // What the shading reads of hit lane k at band pixel bp besides its surface.
  const auto hit_details = [&](int k, std::size_t bp, bool texture) {
    const unsigned g = packet.hit.geomID[k];
    if (texture) write_texture(job.textures[g], packet.hit.primID[k], b1[k], b2[k], &band.texture[2 * bp]);
    if (lit) {
      const double* f = job.scene.triangle_frame(g, packet.hit.primID[k]);
      const Eigen::Vector3d nrm(f[9], f[10], f[11]), d(lanes.dx()[k], lanes.dy()[k], lanes.dz()[k]);
      if (needs.normal) {
        const Eigen::Vector3d facing = detail::facing_normal(d, nrm);
        for (int e = 0; e < 3; ++e) band.normal[3 * bp + e] = facing(e);
      }
      if (needs.cosine) band.cosine[bp] = detail::incidence_cosine(d, nrm);
    }
    if (needs.distance) band.distance[bp] = t[k];
  };
  if (whole) {
    // A miss's geometry id is all bits set, -1 as a surface index.
    const detail::TileOutputs to{band.hit.data() + b,         ws, out.hit ? out.hit + i : nullptr,
                                 out.distance ? out.distance + i : nullptr, out.depth ? out.depth + i : nullptr, ws};
    kernels.write_tile(packet.hit.geomID, t, axial, K, to);
    if (!any) return;   // the shading reads nothing else of a miss
    const unsigned g0 = packet.hit.geomID[0], p0 = packet.hit.primID[0];
    const MeshTexture* one_table =
        one && needs.texture && job.textures[g0].kind == MeshTexture::Kind::table ? &job.textures[g0] : nullptr;
    if (one_table)
      kernels.texture_one(b1, b2, one_table->uv.data() + 6 * static_cast<std::size_t>(p0), K,
                          band.texture.data() + 2 * b, 2 * ws);
    if (one_table && !lit && !needs.distance) return;
    for (int k = 0; k < K; ++k) {
      if (packet.hit.geomID[k] == RTC_INVALID_GEOMETRY_ID) continue;
      const std::size_t bp = b + static_cast<std::size_t>(k / kTile) * ws + static_cast<std::size_t>(k % kTile);
      hit_details(k, bp, needs.texture && !one_table);   // one_table: the texture coordinates are written
    }
    return;
  }
  // A tile at the image's edge: lane by lane, the valid ones only.
  for (int k = 0; k < K; ++k) {
    if (!valid[k]) continue;
    const std::size_t off = static_cast<std::size_t>(k / kTile) * ws + static_cast<std::size_t>(k % kTile);
    const unsigned g = packet.hit.geomID[k];
    const bool hit = g != RTC_INVALID_GEOMETRY_ID;
    band.hit[b + off] = static_cast<std::int32_t>(g);
    if (out.hit) out.hit[i + off] = static_cast<std::int32_t>(g);
    if (out.distance) out.distance[i + off] = hit ? t[k] : kInf;
    if (out.depth) out.depth[i + off] = hit ? t[k] * axial[k] : kInf;
    if (hit) hit_details(k, b + off, needs.texture);
  }
}

// One thread's rays of a band pass: a stream's worth of packets (detail::kStreamRays rays, two
// tiles), their rays in double precision (normalised, traversed, refined) and axial cosines; a
// tile traced packet by packet uses slot 0.
template <int K>
struct BandPackets {
  static constexpr int kPerTile = kTile * kTile / K;
  static constexpr int kStream = static_cast<int>(detail::kStreamRays) / K;
  static_assert(kStream % kPerTile == 0, "a stream is whole tiles");
  static constexpr int kTilesPerStream = kStream / kPerTile;
  alignas(64) typename detail::Packet<K>::RayHit packet[kStream];
  detail::RayLanes<K> lanes[kStream];
  detail::LaneHits<K> refined[kStream]{};
  alignas(64) double axial[kStream][K];
  alignas(64) int valid[K];
  alignas(64) int every[K];   // the mask of a tile inside the image: every lane valid
  explicit BandPackets(const CameraView& camera) {
    const float origin[3] = {static_cast<float>(camera.centre.x()), static_cast<float>(camera.centre.y()),
                             static_cast<float>(camera.centre.z())};
    for (int m = 0; m < kStream; ++m) {
      for (int k = 0; k < K; ++k) {
        lanes[m].ox()[k] = camera.centre.x();
        lanes[m].oy()[k] = camera.centre.y();
        lanes[m].oz()[k] = camera.centre.z();
        // What Embree only reads of a ray (origin, near, time, mask, id, flags) is set once.
        detail::set_lane(packet[m], k, origin, origin);
      }
    }
    for (int k = 0; k < K; ++k) every[k] = -1;
  }
};

// One pass over the band of rows y0 .. y1 - 1 at sub-pixel offset (du, dv): every pixel's first
// hit into `band`; `centre`: the pixel-centre pass, hits refined in double precision and the
// distance, depth and hit of out written too. Two whole tiles at a time go to Embree as one
// stream (rtcIntersectNM, as the casters of rays given by rows): the same hits as packet by packet.
template <int K>
void trace_band(const Job& job, Band& band, int y0, int y1, double du, double dv, bool centre, RTCScene rtc_scene,
                RTCIntersectContext& context) {
  using P = detail::Packet<K>;
  using Slots = BandPackets<K>;
  static_assert(kTile * kTile % K == 0 && K % kTile == 0, "a tile is a whole number of packets of whole rows");
  const CameraView& camera = job.camera;
  const detail::PinholeRays rays(camera);
  const int w = job.width;
  const auto ws = static_cast<std::size_t>(w);
  const PassOutputs out{centre ? job.out.distance : nullptr, centre ? job.out.depth : nullptr,
                        centre ? job.out.hit : nullptr};
  Slots slots(camera);
  const detail::LaneKernels& kernels = detail::selected_lane_kernels();
  detail::PinholeTile tile{band.columns.data(), band.rows, rays.inv_fu, {rays.r0.x(), rays.r0.y(), rays.r0.z()},
                           {rays.r2.x(), rays.r2.y(), rays.r2.z()}};
  if (rays.pinhole) band_ray_terms(band, rays, ws, y0, y1, du, dv);
  // The rays of slot m: the packet of rows ry .. of the tile at column x0 (`whole`: inside the image).
  const auto make_rays = [&](int m, int x0, int ry, bool whole) {
    auto& packet = slots.packet[m];
    detail::RayLanes<K>& lanes = slots.lanes[m];
    double* axial = slots.axial[m];
    if (!whole)
      for (int k = 0; k < K; ++k) slots.valid[k] = x0 + k % kTile < w && y0 + ry + k / kTile < y1 ? -1 : 0;
    for (int k = 0; k < K; ++k) {
      packet.ray.tfar[k] = std::numeric_limits<float>::infinity();   // what Embree writes: the hit
      packet.hit.geomID[k] = RTC_INVALID_GEOMETRY_ID;
    }
    tile.columns = band.columns.data() + x0;
    tile.rows = band.rows + 4 * ry;
    // The rays of cast_pixel_rays by its own operations (the same bits: the pixel centres agree
    // with cast_camera's to the bit on the same triangle), normalised, all lanes at once; a
    // pinhole ray's 1 / |d| is the z of (x, y, 1) normalised: its axial cosine.
    if (!rays.pinhole || !kernels.pinhole_rays(tile, K, lanes.dx(), axial, packet.ray.dir_x)) {
      if (!rays.pinhole) {
        for (int k = 0; k < K; ++k) {
          const double u = static_cast<double>(std::min(x0 + k % kTile, w - 1)) + du,
                       v = static_cast<double>(std::min(y0 + ry + k / kTile, y1 - 1)) + dv;
          const Eigen::Vector3d local = camera.intrinsics.ray(u, v);
          const Eigen::Vector3d d = camera.rotation * local;
          axial[k] = local.z();
          lanes.dx()[k] = d.x(), lanes.dy()[k] = d.y(), lanes.dz()[k] = d.z();
        }
      }
      double inverse_lengths[K];
      detail::normalise_lanes<K>(kernels, lanes, rays.pinhole ? inverse_lengths : nullptr);
      if (rays.pinhole)
        for (int k = 0; k < K; ++k) axial[k] = inverse_lengths[k];
      kernels.to_float(lanes.dx(), 3 * K, packet.ray.dir_x);   // the origins, the camera's centre, are set once
    }
  };
  // Slot m's hits, traversed, refined (the centre pass) and stored.
  const auto store = [&](int m, int x0, int ry, bool whole) {
    auto& packet = slots.packet[m];
    detail::LaneHits<K>& refined = slots.refined[m];
    // Whether any lane hit (the ids of misses alone and to all bits set), and whether every lane
    // is on the same triangle.
    bool any, one;
    detail::lane_classes<K>(packet.hit.geomID, packet.hit.primID, any, one);
    if (centre && any) {
      detail::refine_lanes<K>(job.scene, slots.lanes[m], packet, refined, any, one);
    } else if (!centre && any) {
      for (int k = 0; k < K; ++k) {
        refined.t[k] = packet.ray.tfar[k], refined.b1[k] = packet.hit.u[k], refined.b2[k] = packet.hit.v[k];
      }
    }
    const std::size_t b = static_cast<std::size_t>(ry) * ws + static_cast<std::size_t>(x0);   // lane 0's pixel
    const std::size_t i = static_cast<std::size_t>(y0 + ry) * ws + static_cast<std::size_t>(x0);
    store_packet<K>(job, band, packet, slots.lanes[m], refined, slots.axial[m], slots.valid, whole, any, one, b, i,
                    out);
  };
  constexpr int kRun = Slots::kTilesPerStream * kTile;   // pixels of a stream's tiles along the band
  for (int x0 = 0; x0 < w;) {
    if (x0 + kRun <= w && y0 + kTile <= y1) {   // whole tiles: one stream
      for (int m = 0; m < Slots::kStream; ++m)
        make_rays(m, x0 + m / Slots::kPerTile * kTile, m % Slots::kPerTile * K / kTile, true);
      detail::intersect_stream<K>(rtc_scene, &context, slots.packet, Slots::kStream);
      for (int m = 0; m < Slots::kStream; ++m)
        store(m, x0 + m / Slots::kPerTile * kTile, m % Slots::kPerTile * K / kTile, true);
      x0 += kRun;
      continue;
    }
    // A tile of the last ones in the band, or at the image's edge: packet by packet, masked.
    const bool whole = x0 + kTile <= w && y0 + kTile <= y1;
    for (int q = 0; q < Slots::kPerTile; ++q) {
      const int ry = q * K / kTile;   // the packet's first row in the band
      make_rays(0, x0, ry, whole);
      P::intersect(whole ? slots.every : slots.valid, rtc_scene, &context, &slots.packet[0]);
      store(0, x0, ry, whole);
    }
    x0 += kTile;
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
  // Each textured mesh's uv triples, gathered once for all its hits.
  std::vector<MeshTexture> textures(surfaces.size());
  for (std::size_t m = 0; m < surfaces.size() && needs.texture; ++m) {
    if (surfaces[m].kind == SurfaceShading::Kind::uniform) continue;
    const TriangleMesh& mesh = scene.mesh(m);
    MeshTexture& t = textures[m];
    if (mesh.uv.cols() == 0) {
      t.kind = MeshTexture::Kind::nan;
      continue;
    }
    t.kind = MeshTexture::Kind::table;
    t.uv.resize(6 * static_cast<std::size_t>(mesh.triangles.cols()));
    for (Eigen::Index j = 0; j < mesh.triangles.cols(); ++j)
      for (int v = 0; v < 3; ++v) {
        const auto c = mesh.triangles(v, j);
        t.uv[6 * static_cast<std::size_t>(j) + 2 * v] = mesh.uv(0, c);
        t.uv[6 * static_cast<std::size_t>(j) + 2 * v + 1] = mesh.uv(1, c);
      }
  }
  const Job job{scene, camera, width, height, needs, out, textures};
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
    Band band(kTile * w, w, needs);
    for (int b; !failed && (b = next_band.fetch_add(1)) < bands;) {
      const int y0 = b * kTile, y1 = std::min(height, y0 + kTile);
      const std::size_t n = static_cast<std::size_t>(y1 - y0) * w;
      double* image = out.image + static_cast<std::size_t>(y0) * w;
      if (samples == 0) std::fill(image, image + n, 0.0);
      bool centre_done = false;
      for (std::size_t s = 0; s < samples; ++s) {
        const double du = offsets[2 * s], dv = offsets[2 * s + 1];
        const bool centre = du == 0.0 && dv == 0.0 && !centre_done;
        trace_band_native(job, band, y0, y1, du, dv, centre, rtc_scene, context);
        centre_done = centre_done || centre;
        // The first sample's shading is the sum from zero (no zeroing first); the last one finishes
        // the image as the numpy render does: the sum times exposure / samples, then clipped.
        shade_grey(surfaces, background, lighting, band.view(), n, image, s == 0, s + 1 == samples, scale);
      }
      if (centre_outputs && !centre_done) trace_band_native(job, band, y0, y1, 0.0, 0.0, true, rtc_scene, context);
      if (samples == 0)   // no sample: the zeros finished as the last sample's shading would
        for (std::size_t p = 0; p < n; ++p) image[p] = std::min(std::max(image[p] * scale, 0.0), 1.0);
    }
  });
}

}  // namespace rtsceres
