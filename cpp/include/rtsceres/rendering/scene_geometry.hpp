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
  /// Embree's default: a binned SAH build of one BVH over all meshes.
  medium,
  /// For a scene cast against many times (images, scans of a static scene). The default. Embree
  /// would add spatial splits, but it has none for the robust triangles this scene is built of
  /// (its log at verbose=2: the same BVH8<triangle4v> and builder as medium), so the build and the
  /// traversal are medium's; kept as its own value so a scene asks for what it means.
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
  /// Each triangle of a mesh as one column of 12 doubles: v0, e1 = v1 - v0, e2 = v2 - v0 and the
  /// unit normal (e1 x e2) / |e1 x e2| (0 for a degenerate triangle), computed once here so that
  /// refining a hit reads one contiguous record (no index, vertex and normal lookups one after
  /// another) and its cosine and normal cost no square root.
  using TriangleFrames = Eigen::Matrix<double, 12, Eigen::Dynamic>;
  /// The triangle frames of mesh i (see TriangleFrames).
  const TriangleFrames& triangle_frames(std::size_t i) const { return frames_.at(i); }
  /// Triangle t of mesh i's frame (12 doubles), unchecked: for the casters, which take i and t
  /// from Embree's hits.
  const double* triangle_frame(std::size_t i, std::size_t t) const { return frames_[i].data() + 12 * t; }
  /// The unit normals of mesh i's triangles as columns (rows 9-11 of its frames).
  auto unit_normals(std::size_t i) const { return frames_.at(i).bottomRows<3>(); }
  std::size_t triangle_count() const;

  /// The Embree scene (an RTCScene); for the ray caster.
  void* embree_scene() const;
  /// Rays per packet that Embree traverses natively on this CPU: 16 (AVX-512), 8 (AVX2) or 4 (SSE).
  /// A wider packet than this is split by Embree into narrower ones, at a cost.
  int packet_width() const { return packet_width_; }

 private:
  struct Embree;
  std::vector<TriangleMesh> meshes_;
  std::vector<TriangleFrames> frames_;
  std::unique_ptr<Embree> embree_;
  int packet_width_ = 4;
};

}  // namespace rtsceres
