// Triangle meshes of a 3D scene, held in double precision and as an Intel Embree BVH (single
// precision) for ray traversal.
#pragma once

#include <cstddef>
#include <cstdint>
#include <memory>
#include <vector>

#include <Eigen/Core>

namespace rtsceres {

/// One triangle mesh: vertices as columns (reference frame, metres) and triangles as columns of
/// vertex indices (counter-clockwise seen from the front; the ray caster hits both sides), and
/// optionally texture coordinates (s, t) per vertex (2 x V; empty: none).
struct TriangleMesh {
  Eigen::Matrix3Xd vertices;
  Eigen::Matrix<std::int32_t, 3, Eigen::Dynamic> triangles;
  Eigen::Matrix2Xd uv;
};

/// How long the BVH build may take for how fast a traversal (Embree's build quality). The hits are
/// the same whichever is chosen; only the time a ray takes to find them differs.
enum class BuildQuality {
  /// A quick build (Morton codes) of a slower BVH: for a scene that changes every frame, e.g. a
  /// moving prism, where the build costs more than the rays cast against it.
  low,
  /// Embree's default: a SAH build without spatial splits.
  medium,
  /// SAH with spatial splits: the slowest build, the fastest traversal; for a scene cast against
  /// many times (images, scans of a static scene). The default.
  high,
};

/// An immutable scene of triangle meshes; mesh i is geometry id i of the hits.
///
/// The meshes are kept in double precision (the ray caster refines every hit on them) and copied
/// to single precision into an Embree scene built once here. Safe to cast rays against from any
/// number of threads at once. Throws std::invalid_argument for non-finite vertices, vertex
/// indices out of range, or coordinates beyond the single-precision range.
class SceneGeometry {
 public:
  explicit SceneGeometry(std::vector<TriangleMesh> meshes, BuildQuality quality = BuildQuality::high);
  ~SceneGeometry();
  SceneGeometry(const SceneGeometry&) = delete;
  SceneGeometry& operator=(const SceneGeometry&) = delete;

  std::size_t mesh_count() const { return meshes_.size(); }
  const TriangleMesh& mesh(std::size_t i) const { return meshes_.at(i); }
  /// The unit normals (e1 x e2) / |e1 x e2| of mesh i's triangles as columns (0 for a degenerate
  /// triangle), computed once here so that a hit's cosine and normal cost no square root.
  const Eigen::Matrix3Xd& unit_normals(std::size_t i) const { return unit_normals_.at(i); }
  std::size_t triangle_count() const;

  /// The Embree scene (an RTCScene); for the ray caster.
  void* embree_scene() const;
  /// Rays per packet that Embree traverses natively on this CPU: 16 (AVX-512), 8 (AVX2) or 4 (SSE).
  /// A wider packet than this is split by Embree into narrower ones, at a cost.
  int packet_width() const { return packet_width_; }

 private:
  struct Embree;
  std::vector<TriangleMesh> meshes_;
  std::vector<Eigen::Matrix3Xd> unit_normals_;
  std::unique_ptr<Embree> embree_;
  int packet_width_ = 4;
};

}  // namespace rtsceres
