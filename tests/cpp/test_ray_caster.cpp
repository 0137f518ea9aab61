// Ray casting against planes whose intersections are known in closed form.
#include <cmath>
#include <limits>
#include <random>
#include <stdexcept>
#include <vector>

#include <Eigen/Geometry>
#include <gtest/gtest.h>

#include "rtsceres/rendering/ray_caster.hpp"
#include "rtsceres/rendering/scene_geometry.hpp"

namespace {

using rtsceres::RayHitBuffers;
using rtsceres::SceneGeometry;
using rtsceres::TriangleMesh;

// Round-off of a point at 100-200 m: a few ulps of 200 m (4e-14) times the few operations of the
// refinement; the requirement is 1e-9 m, the single-precision traversal alone errs by ~1e-5 m.
constexpr double kOnSurfaceTolerance = 1e-11;

// A square of side 2 * half on the plane through `centre` spanned by unit vectors a, b.
TriangleMesh quad(const Eigen::Vector3d& centre, const Eigen::Vector3d& a, const Eigen::Vector3d& b, double half) {
  TriangleMesh m;
  m.vertices.resize(3, 4);
  m.vertices.col(0) = centre - half * a - half * b;
  m.vertices.col(1) = centre + half * a - half * b;
  m.vertices.col(2) = centre + half * a + half * b;
  m.vertices.col(3) = centre - half * a + half * b;
  m.triangles.resize(3, 2);
  m.triangles << 0, 0, 1, 2, 2, 3;
  return m;
}

struct Hits {
  explicit Hits(std::size_t n) : distance(n), geometry(n), primitive(n), barycentric(2 * n), cosine(n) {}
  RayHitBuffers buffers() {
    return {distance.data(), geometry.data(), primitive.data(), barycentric.data(), cosine.data()};
  }
  std::vector<double> distance;
  std::vector<std::int32_t> geometry, primitive;
  std::vector<double> barycentric, cosine;
};

TEST(RayCaster, ObliquePlaneAt100mMatchesTheAnalyticDistance) {
  const Eigen::Vector3d centre(30.0, 95.0, 12.0);
  const Eigen::Vector3d normal = Eigen::Vector3d(0.3, -1.0, 0.2).normalized();
  const Eigen::Vector3d a = normal.unitOrthogonal(), b = normal.cross(a);
  SceneGeometry scene({quad(centre, a, b, 20.0)});
  ASSERT_EQ(scene.triangle_count(), 2u);

  std::mt19937 rng(7);
  std::uniform_real_distribution<double> offset(-19.0, 19.0), jitter(-0.2, 0.2);
  const std::size_t n = 4000;
  std::vector<double> origins(3 * n), directions(3 * n);
  for (std::size_t i = 0; i < n; ++i) {
    const Eigen::Vector3d o(jitter(rng), jitter(rng), 1.5 + jitter(rng));
    const Eigen::Vector3d target = centre + offset(rng) * a + offset(rng) * b;
    const Eigen::Vector3d d = (target - o) * (0.5 + i % 3);   // any length
    for (int k = 0; k < 3; ++k) origins[3 * i + k] = o(k), directions[3 * i + k] = d(k);
  }
  Hits hits(n);
  rtsceres::cast_rays(scene, origins.data(), directions.data(), n, hits.buffers(), 2);
  for (std::size_t i = 0; i < n; ++i) {
    const Eigen::Vector3d o = Eigen::Map<const Eigen::Vector3d>(&origins[3 * i]);
    const Eigen::Vector3d d = Eigen::Map<const Eigen::Vector3d>(&directions[3 * i]).normalized();
    ASSERT_EQ(hits.geometry[i], 0);
    const double analytic = normal.dot(centre - o) / normal.dot(d);   // ray-plane distance
    EXPECT_NEAR(hits.distance[i], analytic, kOnSurfaceTolerance) << i;
    const Eigen::Vector3d x = o + hits.distance[i] * d;
    EXPECT_NEAR(normal.dot(x - centre), 0.0, kOnSurfaceTolerance) << i;
    EXPECT_NEAR(hits.cosine[i], std::abs(normal.dot(d)), 1e-12);
    // The barycentric coordinates reproduce the point on the hit triangle.
    const TriangleMesh& m = scene.mesh(0);
    const auto tri = m.triangles.col(hits.primitive[i]);
    const double b1 = hits.barycentric[2 * i], b2 = hits.barycentric[2 * i + 1];
    const Eigen::Vector3d y = (1 - b1 - b2) * m.vertices.col(tri(0)) + b1 * m.vertices.col(tri(1)) +
                              b2 * m.vertices.col(tri(2));
    EXPECT_LT((x - y).norm(), kOnSurfaceTolerance) << i;
  }
}

TEST(RayCaster, FirstOfTwoPlanesMissesAndRaysBehind) {
  const Eigen::Vector3d x(1, 0, 0), y(0, 1, 0);
  SceneGeometry scene({quad({0, 0, 10}, x, y, 1.0), quad({0, 0, 20}, x, y, 5.0)});
  const std::vector<double> origins = {0, 0, 0, 3, 0, 0, 0, 0, 0, 0, 0, 15};
  const std::vector<double> directions = {0, 0, 1, 0, 0, 1, 0, 0, -1, 0, 0, -2};
  Hits hits(4);
  rtsceres::cast_rays(scene, origins.data(), directions.data(), 4, hits.buffers());
  EXPECT_EQ(hits.geometry[0], 0);
  EXPECT_DOUBLE_EQ(hits.distance[0], 10.0);
  EXPECT_EQ(hits.geometry[1], 1);   // beside the small near quad, onto the far one
  EXPECT_DOUBLE_EQ(hits.distance[1], 20.0);
  EXPECT_EQ(hits.geometry[2], -1);  // away from everything
  EXPECT_TRUE(std::isinf(hits.distance[2]));
  EXPECT_EQ(hits.primitive[2], -1);
  EXPECT_EQ(hits.geometry[3], 0);   // from between the planes back to the near one
  EXPECT_DOUBLE_EQ(hits.distance[3], 5.0);
}

// The first hit of a ray by testing every triangle (Moller-Trumbore in double precision, with its
// inside test): index and distance of the nearest and the distance of the next nearest, or -1.
struct BruteHit {
  int triangle = -1;
  double distance = std::numeric_limits<double>::infinity(), next = std::numeric_limits<double>::infinity();
};
BruteHit brute_force_hit(const TriangleMesh& m, const Eigen::Vector3d& o, const Eigen::Vector3d& d) {
  BruteHit best;
  for (Eigen::Index j = 0; j < m.triangles.cols(); ++j) {
    const Eigen::Vector3d v0 = m.vertices.col(m.triangles(0, j)), e1 = m.vertices.col(m.triangles(1, j)) - v0,
                          e2 = m.vertices.col(m.triangles(2, j)) - v0;
    const Eigen::Vector3d p = d.cross(e2), s = o - v0, q = s.cross(e1);
    const double det = e1.dot(p);
    if (std::abs(det) < 1e-14) continue;
    const double u = s.dot(p) / det, v = d.dot(q) / det, t = e2.dot(q) / det;
    if (u < 0.0 || v < 0.0 || u + v > 1.0 || t <= 0.0) continue;
    if (t < best.distance) {
      best.next = best.distance;
      best.distance = t;
      best.triangle = static_cast<int>(j);
    } else if (t < best.next) {
      best.next = t;
    }
  }
  return best;
}

// Rays go to Embree in streams of packets: a cast of any length (a stream's last packet short, a
// stream of fewer packets) and of rays in every direction (a stream whose rays point into
// different octants, which Embree traverses packet by packet) finds every ray's first hit.
TEST(RayCaster, StreamsOfAnyLengthAndDirectionFindTheBruteForceHits) {
  // Bumpy ground of 2 x 12 x 12 triangles around the origin, 2 m below it.
  const int cells = 12;
  std::mt19937 rng(11);
  std::uniform_real_distribution<double> bump(-0.4, 0.4), unit(-1.0, 1.0), jitter(-0.3, 0.3);
  TriangleMesh ground;
  ground.vertices.resize(3, (cells + 1) * (cells + 1));
  for (int r = 0; r <= cells; ++r)
    for (int c = 0; c <= cells; ++c)
      ground.vertices.col(r * (cells + 1) + c) = Eigen::Vector3d(2.0 * c - cells, 2.0 * r - cells, -2.0 + bump(rng));
  ground.triangles.resize(3, 2 * cells * cells);
  for (int r = 0, j = 0; r < cells; ++r)
    for (int c = 0; c < cells; ++c) {
      const int a = r * (cells + 1) + c, b = a + 1, e = a + cells + 2, f = a + cells + 1;
      ground.triangles.col(j++) << a, b, e;
      ground.triangles.col(j++) << a, e, f;
    }
  SceneGeometry scene({ground});

  // Every third ray from a jittered origin, directions all round (up ones miss), lengths 0.5-2.
  const std::size_t most = 101;
  std::vector<double> origins(3 * most), directions(3 * most);
  for (std::size_t i = 0; i < most; ++i) {
    const Eigen::Vector3d o = i % 3 == 0 ? Eigen::Vector3d(jitter(rng), jitter(rng), jitter(rng)) : Eigen::Vector3d::Zero();
    Eigen::Vector3d d(unit(rng), unit(rng), unit(rng) - 0.5);
    d *= (0.5 + 1.5 * (unit(rng) + 1.0) / 2.0) / d.norm();
    for (int k = 0; k < 3; ++k) origins[3 * i + k] = o(k), directions[3 * i + k] = d(k);
  }
  int hit = 0;
  for (const std::size_t n : {1, 3, 7, 8, 9, 31, 32, 33, 40, 64, 65, 101}) {
    Hits hits(n);
    rtsceres::cast_rays(scene, origins.data(), directions.data(), n, hits.buffers(), n == most ? 2 : 1);
    for (std::size_t i = 0; i < n; ++i) {
      const Eigen::Vector3d o = Eigen::Map<const Eigen::Vector3d>(&origins[3 * i]);
      const Eigen::Vector3d d = Eigen::Map<const Eigen::Vector3d>(&directions[3 * i]).normalized();
      const BruteHit expected = brute_force_hit(ground, o, d);
      if (expected.triangle < 0) {
        EXPECT_EQ(hits.geometry[i], -1) << n << " rays, ray " << i;
        continue;
      }
      ++hit;
      ASSERT_EQ(hits.geometry[i], 0) << n << " rays, ray " << i;
      EXPECT_NEAR(hits.distance[i], expected.distance, kOnSurfaceTolerance) << n << " rays, ray " << i;
      // The same triangle unless the ray meets two at one distance (through their shared edge).
      if (expected.next - expected.distance > 1e-9) {
        EXPECT_EQ(hits.primitive[i], expected.triangle) << n << " rays, ray " << i;
      }
    }
  }
  EXPECT_GT(hit, 200);   // most rays point down onto the ground: the test tests hits, not misses
}

TEST(RayCaster, RejectsBadInput) {
  TriangleMesh bad = quad({0, 0, 10}, {1, 0, 0}, {0, 1, 0}, 1.0);
  bad.triangles(2, 1) = 4;
  EXPECT_THROW(SceneGeometry({bad}), std::invalid_argument);
  bad = quad({0, 0, 10}, {1, 0, 0}, {0, 1, 0}, 1.0);
  bad.vertices(0, 0) = std::numeric_limits<double>::quiet_NaN();
  EXPECT_THROW(SceneGeometry({bad}), std::invalid_argument);

  SceneGeometry scene({quad({0, 0, 10}, {1, 0, 0}, {0, 1, 0}, 1.0)});
  const std::vector<double> o = {0, 0, 0}, zero = {0, 0, 0}, nan = {0, std::nan(""), 1};
  Hits hits(1);
  EXPECT_THROW(rtsceres::cast_rays(scene, o.data(), zero.data(), 1, hits.buffers()), std::invalid_argument);
  EXPECT_THROW(rtsceres::cast_rays(scene, o.data(), nan.data(), 1, hits.buffers()), std::invalid_argument);
}

TEST(RayCaster, EmptySceneMissesEverything) {
  SceneGeometry scene({});
  const std::vector<double> o = {0, 0, 0}, d = {0, 0, 1};
  Hits hits(1);
  rtsceres::cast_rays(scene, o.data(), d.data(), 1, hits.buffers());
  EXPECT_EQ(hits.geometry[0], -1);
}

}  // namespace
