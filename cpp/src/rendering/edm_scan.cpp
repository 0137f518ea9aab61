// EDM scans: tool poses of a block of pointings, their EDM rays cast in packets of neighbours,
// distances, points and intensities written straight to the caller's buffers.
#include "rtsceres/rendering/edm_scan.hpp"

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

constexpr unsigned kInvalid = RTC_INVALID_GEOMETRY_ID;

// Packets whose poses are computed by one call of the pose kernel: 32 packets of 16 rays are 512
// poses, 64 KiB, which stay in L2 between the kernel writing them and the packets reading them.
constexpr std::size_t kPacketsPerBlock = 32;

// The packets of a scan: packet p covers lanes along an axis of `along` pointings (index step
// `along_step`), strip p / across of K of them, at position p % across of the other axis (step
// `across_step`). Consecutive packets are neighbours across, so they meet the scene close
// together too.
struct PacketLayout {
  std::size_t along, along_step, across, across_step;

  static PacketLayout of(const ScanPointings& s) {
    if (s.packets_along_rows) return {s.rows, s.cols, s.cols, 1};
    return {s.rows * s.cols, 1, 1, 0};
  }
  std::size_t packets(std::size_t K) const { return (along + K - 1) / K * across; }
  // The pointings of packet p into index[0 .. K - 1] (lanes beyond the end repeat the last one);
  // returns how many are real.
  std::size_t lanes(std::size_t p, std::size_t K, std::size_t* index) const {
    const std::size_t first = p / across * K, at = p % across;
    const std::size_t n = std::min(K, along - first);
    for (std::size_t k = 0; k < K; ++k) index[k] = (first + std::min(k, n - 1)) * along_step + at * across_step;
    return n;
  }
};

// The hit of lane k written to pointing i: the distance along the unit direction (the EDM axis),
// the point o + t d, the intensity of the surface.
template <int K, class RayHit>
void write_lane(const detail::RayLanes<K>& r, const RayHit& packet, const detail::LaneHits<K>& h, int k,
                std::size_t i, const double* reflectivity, const ScanBuffers& out) {
  const unsigned g = packet.hit.geomID[k];
  double* point = out.points + 3 * i;
  if (g == kInvalid) {
    out.distance[i] = std::numeric_limits<double>::infinity();
    out.geometry[i] = -1;
    out.intensity[i] = 0.0;
    point[0] = point[1] = point[2] = std::numeric_limits<double>::quiet_NaN();
    return;
  }
  const double t = h.t[k];
  out.distance[i] = t;
  out.geometry[i] = static_cast<std::int32_t>(g);
  out.intensity[i] = reflectivity[g] * detail::incidence_cosine(h.dn[k]);
  point[0] = r.ox()[k] + t * r.dx()[k];
  point[1] = r.oy()[k] + t * r.dy()[k];
  point[2] = r.oz()[k] + t * r.dz()[k];
}

// Packets begin .. end - 1 of width K: the poses of their pointings in one call, then each packet's
// rays (t, z of each pose) prepared, traversed, refined and written.
template <int K>
void scan_packets(const SceneGeometry& scene, const KinematicModel& model, const std::string& tool,
                  const ScanPointings& s, const PacketLayout& layout, const double* reflectivity,
                  std::size_t begin, std::size_t end, const ScanBuffers& out) {
  detail::PacketStream<K> stream(scene);
  constexpr std::size_t kStream = detail::PacketStream<K>::kPackets;
  static_assert(kPacketsPerBlock % kStream == 0, "a block is whole streams");
  alignas(64) double phi[kPacketsPerBlock * K], theta[kPacketsPerBlock * K], poses[16 * kPacketsPerBlock * K];
  std::size_t index[kPacketsPerBlock * K], real[kPacketsPerBlock];
  double rows_o[3 * K], rows_d[3 * K];
  for (std::size_t block = begin; block < end; block += kPacketsPerBlock) {
    const std::size_t packets = std::min(kPacketsPerBlock, end - block);
    for (std::size_t p = 0; p < packets; ++p) real[p] = layout.lanes(block + p, K, index + p * K);
    for (std::size_t j = 0; j < packets * K; ++j) phi[j] = s.phi[index[j]], theta[j] = s.theta[index[j]];
    model.tool_poses(tool, phi, theta, packets * K, poses, PoseStores::cached, 1);
    for (std::size_t first = 0; first < packets; first += kStream) {
      const std::size_t in_stream = std::min(kStream, packets - first);
      for (std::size_t m = 0; m < in_stream; ++m) {
        const std::size_t p = first + m;
        for (int k = 0; k < K; ++k) {
          const double* pose = poses + 16 * (p * K + k);   // row-major: t = column 3, z = column 2
          for (int c = 0; c < 3; ++c) rows_o[3 * k + c] = pose[4 * c + 3], rows_d[3 * k + c] = pose[4 * c + 2];
        }
        // A valid model's poses are finite with unit axes: nothing to check.
        stream.prepare(m, rows_o, rows_d, K, [](const detail::RayLanes<K>&) {});
      }
      stream.intersect(in_stream, real + first);
      for (std::size_t m = 0; m < in_stream; ++m)
        for (std::size_t k = 0; k < real[first + m]; ++k)
          write_lane<K>(stream.r[m], stream.packet[m], stream.h[m], static_cast<int>(k), index[(first + m) * K + k],
                        reflectivity, out);
    }
  }
}

void scan_packets_native(const SceneGeometry& scene, const KinematicModel& model, const std::string& tool,
                         const ScanPointings& s, const PacketLayout& layout, const double* reflectivity,
                         std::size_t begin, std::size_t end, const ScanBuffers& out) {
  switch (scene.packet_width()) {
    case 16: return scan_packets<16>(scene, model, tool, s, layout, reflectivity, begin, end, out);
    case 8: return scan_packets<8>(scene, model, tool, s, layout, reflectivity, begin, end, out);
    default: return scan_packets<4>(scene, model, tool, s, layout, reflectivity, begin, end, out);
  }
}

// What scan_edm requires before it writes anything; the messages are built only on failure.
void require_scan(const SceneGeometry& scene, const KinematicModel& model, const std::string& tool,
                  const ScanPointings& s, const double* reflectivity) {
  model.validate();
  if (model.dof() != 2)
    throw std::invalid_argument("a scan needs a 2-joint model (phi, theta); this model has " +
                                std::to_string(model.dof()) + " joints");
  model.tool(tool);   // names the known tools if `tool` is not one
  const std::size_t count = s.rows * s.cols;
  for (std::size_t i = 0; i < count; ++i)
    if (!(std::isfinite(s.phi[i]) && std::isfinite(s.theta[i])))
      throw std::invalid_argument("pointing " + std::to_string(i) +
                                  " of the scan has a non-finite angle; pass finite phi and theta (rad)");
  for (std::size_t g = 0; g < scene.mesh_count(); ++g)
    if (!(reflectivity[g] >= 0.0 && reflectivity[g] <= 1.0))
      throw std::invalid_argument("the reflectivity of mesh " + std::to_string(g) +
                                  " must lie in [0, 1]; pass one value per mesh");
}

}  // namespace

void scan_edm(const SceneGeometry& scene, const KinematicModel& model, const std::string& tool,
              const ScanPointings& pointings, const double* reflectivity, const ScanBuffers& out, int threads) {
  require_scan(scene, model, tool, pointings, reflectivity);
  const PacketLayout layout = PacketLayout::of(pointings);
  const std::size_t count = pointings.rows * pointings.cols;
  if (count == 0) return;
  const std::size_t packets = layout.packets(static_cast<std::size_t>(scene.packet_width()));
  const unsigned n_threads = detail::thread_count(threads, count);
  if (n_threads <= 1) {
    scan_packets_native(scene, model, tool, pointings, layout, reflectivity, 0, packets, out);
    return;
  }
  // Blocks of packets handed out to the threads as they finish (sky is cheap, terrain is not).
  constexpr std::size_t kBlock = 8 * kPacketsPerBlock;
  std::atomic<std::size_t> next{0};
  detail::run_on_threads(n_threads, [&](const std::atomic<bool>& failed) {
    for (std::size_t begin; !failed && (begin = next.fetch_add(kBlock)) < packets;)
      scan_packets_native(scene, model, tool, pointings, layout, reflectivity, begin,
                          std::min(packets, begin + kBlock), out);
  });
}

}  // namespace rtsceres
