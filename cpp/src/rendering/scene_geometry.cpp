// Triangle meshes and their Embree scene.
#include "rtsceres/rendering/scene_geometry.hpp"

#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>
#include <system_error>
#include <thread>

#include <Eigen/Geometry>
#include <embree3/rtcore.h>

#include "rtsceres/errors.hpp"

namespace rtsceres {

struct SceneGeometry::Embree {
  RTCDevice device = nullptr;
  RTCScene scene = nullptr;
  ~Embree() {
    if (scene) rtcReleaseScene(scene);
    if (device) rtcReleaseDevice(device);
  }
};

namespace {

void require_no_embree_error(RTCDevice device, const char* what) {
  const RTCError error = rtcGetDeviceError(device);
  if (error == RTC_ERROR_OUT_OF_MEMORY) throw std::bad_alloc();
  if (error != RTC_ERROR_NONE)
    throw std::runtime_error(std::string("scene geometry: Embree failed to ") + what + " (error " +
                             std::to_string(static_cast<int>(error)) + ")");
}

void validate(const TriangleMesh& mesh, std::size_t index) {
  const std::string name = "scene geometry: mesh " + std::to_string(index);
  require_finite(mesh.vertices, name + " vertices");
  // Single precision holds 3.4e38; Embree's traversal needs coordinates well inside it.
  require(mesh.vertices.size() == 0 || mesh.vertices.cwiseAbs().maxCoeff() < 1e18,
          name + " has coordinates beyond 1e18 m; shift the scene towards the instrument");
  const auto n = static_cast<std::int64_t>(mesh.vertices.cols());
  require(mesh.uv.cols() == 0 || mesh.uv.cols() == n,
          name + " has " + std::to_string(mesh.uv.cols()) + " texture coordinates for " + std::to_string(n) +
              " vertices; give one (s, t) per vertex or none");
  require_finite(mesh.uv, name + " texture coordinates");
  // The message is built only on failure: this runs on every vertex index of the scene.
  for (Eigen::Index t = 0; t < mesh.triangles.cols(); ++t)
    for (int k = 0; k < 3; ++k) {
      const std::int64_t i = mesh.triangles(k, t);
      if (i < 0 || i >= n)
        throw std::invalid_argument(name + ": triangle " + std::to_string(t) + " uses vertex " + std::to_string(i) +
                                    " of " + std::to_string(n) + "; vertex indices must lie in [0, vertex count)");
    }
}

/// Each triangle's frame (SceneGeometry::TriangleFrames) into `frames`, allocated to size.
void fill_frames(const TriangleMesh& mesh, SceneGeometry::TriangleFrames& frames) {
  for (Eigen::Index t = 0; t < mesh.triangles.cols(); ++t) {
    const Eigen::Vector3d v0 = mesh.vertices.col(mesh.triangles(0, t));
    const Eigen::Vector3d e1 = mesh.vertices.col(mesh.triangles(1, t)) - v0;
    const Eigen::Vector3d e2 = mesh.vertices.col(mesh.triangles(2, t)) - v0;
    const Eigen::Vector3d n = e1.cross(e2);
    const double norm = n.norm();
    frames.col(t) << v0, e1, e2, (norm > 0.0 ? Eigen::Vector3d(n / norm) : Eigen::Vector3d::Zero());
  }
}

/// Fewer triangles than this are framed on the building thread: their frames take less time
/// (~25 ns a triangle) than starting a thread (tens of microseconds), e.g. a moving prism's
/// scene rebuilt every frame.
constexpr std::size_t kFramesOnTheirOwnThread = 16384;

/// fill_frames of every mesh on a thread of its own, joined by join() or, if the build throws
/// first, by the destructor (the thread reads the meshes and writes the frames being unwound).
/// Without a thread to spare (std::thread failed to start) the frames are filled right here.
class FramesThread {
 public:
  FramesThread(const std::vector<TriangleMesh>& meshes, std::vector<SceneGeometry::TriangleFrames>& frames) {
    const auto fill = [&meshes, &frames] {
      for (std::size_t i = 0; i < meshes.size(); ++i) fill_frames(meshes[i], frames[i]);
    };
    std::size_t triangles = 0;
    for (const TriangleMesh& mesh : meshes) triangles += static_cast<std::size_t>(mesh.triangles.cols());
    if (triangles < kFramesOnTheirOwnThread) {
      fill();
      return;
    }
    try {
      thread_ = std::thread(fill);
    } catch (const std::system_error&) {
      fill();
    }
  }
  ~FramesThread() { join(); }
  FramesThread(const FramesThread&) = delete;
  FramesThread& operator=(const FramesThread&) = delete;
  void join() {
    if (thread_.joinable()) thread_.join();
  }

 private:
  std::thread thread_;
};

RTCBuildQuality embree_quality(BuildQuality quality) {
  switch (quality) {
    case BuildQuality::low: return RTC_BUILD_QUALITY_LOW;
    case BuildQuality::medium: return RTC_BUILD_QUALITY_MEDIUM;
    case BuildQuality::high: break;
  }
  return RTC_BUILD_QUALITY_HIGH;
}

}  // namespace

SceneGeometry::SceneGeometry(std::vector<TriangleMesh> meshes, BuildQuality quality) : meshes_(std::move(meshes)) {
  for (std::size_t i = 0; i < meshes_.size(); ++i) validate(meshes_[i], i);
  // The frames are filled on a thread of their own while Embree copies and builds: its build
  // leaves a core idle in its serial phases, and the two need nothing of each other. Allocated
  // here, so the thread only writes (nothing in it can throw).
  frames_.reserve(meshes_.size());
  for (const TriangleMesh& mesh : meshes_) frames_.emplace_back(12, mesh.triangles.cols());
  FramesThread frames_thread(meshes_, frames_);
  embree_ = std::make_unique<Embree>();
  embree_->device = rtcNewDevice(nullptr);
  if (!embree_->device) throw std::runtime_error("scene geometry: Embree could not create a device");
  if (rtcGetDeviceProperty(embree_->device, RTC_DEVICE_PROPERTY_NATIVE_RAY16_SUPPORTED))
    packet_width_ = 16;
  else if (rtcGetDeviceProperty(embree_->device, RTC_DEVICE_PROPERTY_NATIVE_RAY8_SUPPORTED))
    packet_width_ = 8;
  embree_->scene = rtcNewScene(embree_->device);
  // Robust traversal: no triangle is missed through edges shared by two triangles.
  rtcSetSceneFlags(embree_->scene, RTC_SCENE_FLAG_ROBUST);
  rtcSetSceneBuildQuality(embree_->scene, embree_quality(quality));
  for (std::size_t i = 0; i < meshes_.size(); ++i) {
    const TriangleMesh& mesh = meshes_[i];
    RTCGeometry geometry = rtcNewGeometry(embree_->device, RTC_GEOMETRY_TYPE_TRIANGLE);
    // A low-quality scene is two-level (one BVH per mesh): each mesh's own BVH then builds fast too.
    if (quality != BuildQuality::high) rtcSetGeometryBuildQuality(geometry, embree_quality(quality));
    // Embree reads vertices with 16-byte loads: one padding float after the last vertex.
    auto* vertices = static_cast<float*>(rtcSetNewGeometryBuffer(
        geometry, RTC_BUFFER_TYPE_VERTEX, 0, RTC_FORMAT_FLOAT3, 3 * sizeof(float),
        static_cast<std::size_t>(mesh.vertices.cols()) + 1));
    // The index buffer is the mesh's own (3 x T int32, column-major: one triangle's three indices
    // after another, validated above to lie in [0, V), the same bits as unsigned), shared with
    // Embree for the scene's life instead of copied.
    const auto triangle_count = static_cast<std::size_t>(mesh.triangles.cols());
    static_assert(sizeof(std::int32_t) == sizeof(unsigned), "Embree's UINT3 indices are the mesh's int32 bits");
    if (triangle_count > 0)
      rtcSetSharedGeometryBuffer(geometry, RTC_BUFFER_TYPE_INDEX, 0, RTC_FORMAT_UINT3, mesh.triangles.data(), 0,
                                 3 * sizeof(unsigned), triangle_count);
    else
      rtcSetNewGeometryBuffer(geometry, RTC_BUFFER_TYPE_INDEX, 0, RTC_FORMAT_UINT3, 3 * sizeof(unsigned), 0);
    if (!vertices) {
      rtcReleaseGeometry(geometry);
      require_no_embree_error(embree_->device, "allocate a mesh");
      throw std::bad_alloc();
    }
    for (Eigen::Index v = 0; v < mesh.vertices.cols(); ++v)
      for (int k = 0; k < 3; ++k) vertices[3 * v + k] = static_cast<float>(mesh.vertices(k, v));
    rtcCommitGeometry(geometry);
    rtcAttachGeometryByID(embree_->scene, geometry, static_cast<unsigned>(i));
    rtcReleaseGeometry(geometry);
  }
  rtcCommitScene(embree_->scene);
  frames_thread.join();
  require_no_embree_error(embree_->device, "build the scene");
}

SceneGeometry::~SceneGeometry() = default;

std::size_t SceneGeometry::triangle_count() const {
  std::size_t n = 0;
  for (const auto& m : meshes_) n += static_cast<std::size_t>(m.triangles.cols());
  return n;
}

void* SceneGeometry::embree_scene() const { return embree_->scene; }

}  // namespace rtsceres
