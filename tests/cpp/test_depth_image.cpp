// Depth images (render_depth) against the refined hits of cast_pixel_rays on the same rays.
#include <cmath>
#include <limits>
#include <random>
#include <vector>

#include <gtest/gtest.h>

#include "rtsceres/rendering/camera_rays.hpp"
#include "rtsceres/rendering/depth_image.hpp"
#include "rtsceres/rendering/ray_caster.hpp"
#include "rtsceres/rendering/scene_geometry.hpp"
#include "random_models.hpp"

namespace {

using namespace rtsceres;

// render_depth's depth is Embree's single-precision hit distance: float's 6e-8 relative rounding
// of origin, direction and distance, grown by the ~20 operations of the traversal's intersection
// test and by the boards' obliquity (up to ~10x); 1e-5 of the depth bounds that with margin, and
// is still far below the gap between the two boards (a wrong surface would be off by metres).
constexpr double kSingleRelative = 1e-5;
// Two refinements in double precision of the same hit: ~20 operations of a few ulps each.
constexpr double kRoundOff = 1e-12;

TriangleMesh board(const Eigen::Vector3d& origin, const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
  TriangleMesh m;
  m.vertices.resize(3, 4);
  m.vertices << origin, origin + a, origin + a + b, origin + b;
  m.triangles.resize(3, 2);
  m.triangles << 0, 0, 1, 2, 2, 3;
  return m;
}

struct Reference {
  std::vector<double> distance, barycentric, cosine, axial;
  std::vector<std::int32_t> geometry, primitive;
};

Reference reference(const SceneGeometry& scene, const CameraView& camera, int w, int h, double du, double dv) {
  const std::size_t n = static_cast<std::size_t>(w) * h;
  Reference r{std::vector<double>(n), std::vector<double>(2 * n), std::vector<double>(n), std::vector<double>(n),
              std::vector<std::int32_t>(n), std::vector<std::int32_t>(n)};
  const RayHitBuffers out{r.distance.data(), r.geometry.data(), r.primitive.data(), r.barycentric.data(),
                          r.cosine.data()};
  cast_pixel_rays(scene, camera, w, h, du, dv, out, r.axial.data(), 1);
  return r;
}

TEST(DepthImage, MatchesTheRefinedHitsOfTheSameRaysOnEveryPixel) {
  std::mt19937 rng(11);
  KinematicModel model = rtsceres::testing::random_model(rng);
  model.cameras["cam"].distortion = LensDistortion{-0.12, 0.03, 4e-4, -3e-4, -0.005};
  const double controls[2] = {0.4, 1.2};
  CameraView camera = CameraView::of(model, "cam", controls);
  CameraIntrinsics& k = camera.intrinsics;  // the whole sensor in a small image (as test_camera_rays)
  k.fu /= 10, k.fv /= 10, k.skew /= 10, k.cu /= 10, k.cv /= 10;
  const Eigen::Vector3d x = camera.rotation.col(0), y = camera.rotation.col(1), z = camera.rotation.col(2);
  // A small oblique board 6 m ahead in front of a large wall 9 m ahead; the wall's edge is in view
  // so that some pixels miss.
  const Eigen::Vector3d a = 3.0 * (std::cos(0.5) * x + std::sin(0.5) * z), b = 2.0 * y;
  const SceneGeometry scene({board(camera.centre + 6.0 * z - a / 2 - b / 2, a, b),
                             board(camera.centre + 9.0 * z - 3.0 * x - 8.0 * y, 30.0 * x, 16.0 * y)});
  const int w = 67, h = 49;  // not multiples of the 4 x 4 packets: partial tiles at the right and bottom
  const double du = 0.25, dv = -0.4;
  const Reference ref = reference(scene, camera, w, h, du, dv);
  std::vector<double> depth(static_cast<std::size_t>(w) * h, -1.0);
  std::vector<std::int32_t> geometry(depth.size(), -7);
  render_depth(scene, camera, w, h, du, dv, {depth.data(), geometry.data()}, 2);
  std::size_t hits[3] = {0, 0, 0};
  for (std::size_t i = 0; i < depth.size(); ++i) {
    ASSERT_EQ(geometry[i], ref.geometry[i]) << i;
    ++hits[geometry[i] + 1];
    if (ref.geometry[i] < 0) {
      EXPECT_EQ(depth[i], std::numeric_limits<double>::infinity()) << i;
    } else {
      const double expected = ref.distance[i] * ref.axial[i];
      EXPECT_NEAR(depth[i], expected, kSingleRelative * expected) << i;
    }
  }
  // Every kind of pixel is there: misses, the board and the wall.
  EXPECT_GT(hits[0], 0u);
  EXPECT_GT(hits[1], 0u);
  EXPECT_GT(hits[2], 0u);

  // Depth alone (no id buffer) is the same depth.
  std::vector<double> alone(depth.size());
  render_depth(scene, camera, w, h, du, dv, {alone.data()}, 1);
  EXPECT_EQ(alone, depth);
}

TEST(DepthImage, EveryBuildQualityFindsTheSameHits) {
  std::mt19937 rng(12);
  KinematicModel model = rtsceres::testing::random_model(rng);
  const double controls[2] = {1.0, 1.3};
  CameraView camera = CameraView::of(model, "cam", controls);
  CameraIntrinsics& k = camera.intrinsics;
  k.fu /= 10, k.fv /= 10, k.skew /= 10, k.cu /= 10, k.cv /= 10;
  const Eigen::Vector3d x = camera.rotation.col(0), y = camera.rotation.col(1), z = camera.rotation.col(2);
  // A fan of boards at different depths and angles: a BVH with more than one leaf.
  std::vector<TriangleMesh> meshes;
  for (int i = 0; i < 12; ++i) {
    const double angle = 0.25 * i;
    meshes.push_back(board(camera.centre + (5.0 + i) * z + (i % 4 - 2.0) * x + (i / 4 - 1.5) * y,
                           1.5 * (std::cos(angle) * x + std::sin(angle) * z), 1.2 * y));
  }
  const int w = 64, h = 48;
  std::vector<std::vector<double>> depths;
  for (BuildQuality quality : {BuildQuality::low, BuildQuality::medium, BuildQuality::high}) {
    const SceneGeometry scene(meshes, quality);
    const Reference ref = reference(scene, camera, w, h, 0.0, 0.0);
    depths.push_back(ref.distance);
  }
  // The same surfaces at the same refined distances (a ray on a quad's diagonal may meet either of
  // its triangles, whose refinements differ by round-off: kRoundOff).
  std::size_t hits = 0;
  for (std::size_t i = 0; i < depths[2].size(); ++i) {
    const double d = depths[2][i];
    hits += std::isfinite(d);
    for (int q = 0; q < 2; ++q) {
      ASSERT_EQ(std::isfinite(depths[q][i]), std::isfinite(d)) << q << " " << i;
      if (std::isfinite(d)) {
        EXPECT_NEAR(depths[q][i], d, kRoundOff * d) << q << " " << i;
      }
    }
  }
  EXPECT_GT(hits, depths[2].size() / 10);
}

TEST(DepthImage, RejectsABadSizeOrOffset) {
  std::mt19937 rng(13);
  const KinematicModel model = rtsceres::testing::random_model(rng);
  const double controls[2] = {0.0, 1.0};
  const CameraView camera = CameraView::of(model, "cam", controls);
  const SceneGeometry scene({board({0, 0, 5}, {1, 0, 0}, {0, 1, 0})});
  std::vector<double> depth(4);
  EXPECT_THROW(render_depth(scene, camera, -2, 2, 0.0, 0.0, {depth.data()}), std::invalid_argument);
  EXPECT_THROW(render_depth(scene, camera, 2, 2, std::nan(""), 0.0, {depth.data()}), std::invalid_argument);
}

}  // namespace
