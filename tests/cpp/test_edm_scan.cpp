// EDM scans against the ray caster fed with the tool poses' own rays, and against a box whose
// faces are known planes.
#include <cmath>
#include <cstdint>
#include <limits>
#include <random>
#include <stdexcept>
#include <vector>

#include <Eigen/Geometry>
#include <gtest/gtest.h>

#include "random_models.hpp"
#include "rtsceres/rendering/edm_scan.hpp"
#include "rtsceres/rendering/ray_caster.hpp"

namespace {

using rtsceres::KinematicModel;
using rtsceres::SceneGeometry;
using rtsceres::TriangleMesh;

// A point 50 m away lies on its face to a few ulps of 50 m times the refinement's few operations
// (the requirement is 1e-9 m; the single-precision traversal alone errs by ~1e-5 m).
constexpr double kOnSurfaceTolerance = 1e-11;
constexpr double kHalf = 50.0;   // the box's half side (m)

// The faces of the cube |x|, |y|, |z| <= kHalf but its top (z = +kHalf): rays upwards miss.
TriangleMesh open_box() {
  TriangleMesh m;
  m.vertices.resize(3, 8);
  for (int i = 0; i < 8; ++i)
    m.vertices.col(i) << (i & 1 ? kHalf : -kHalf), (i & 2 ? kHalf : -kHalf), (i & 4 ? kHalf : -kHalf);
  const int faces[5][4] = {{0, 1, 3, 2}, {0, 1, 5, 4}, {2, 3, 7, 6}, {0, 2, 6, 4}, {1, 3, 7, 5}};
  m.triangles.resize(3, 10);
  for (int f = 0; f < 5; ++f) {
    m.triangles.col(2 * f) << faces[f][0], faces[f][1], faces[f][2];
    m.triangles.col(2 * f + 1) << faces[f][0], faces[f][2], faces[f][3];
  }
  return m;
}

// A 20 m square centred on `centre`, normal to the unit vector `normal`: a second mesh inside the box.
TriangleMesh panel(const Eigen::Vector3d& centre, const Eigen::Vector3d& normal) {
  const Eigen::Vector3d a = 10.0 * normal.unitOrthogonal(), b = 10.0 * normal.cross(normal.unitOrthogonal());
  TriangleMesh m;
  m.vertices.resize(3, 4);
  m.vertices.col(0) = centre - a - b;
  m.vertices.col(1) = centre + a - b;
  m.vertices.col(2) = centre + a + b;
  m.vertices.col(3) = centre - a + b;
  m.triangles.resize(3, 2);
  m.triangles << 0, 0, 1, 2, 2, 3;
  return m;
}

struct Scan {
  explicit Scan(std::size_t n)
      : distance(n, -7.0), intensity(n, -7.0), points(3 * n, -7.0), geometry(n, -7) {}
  rtsceres::ScanBuffers buffers() { return {distance.data(), geometry.data(), intensity.data(), points.data()}; }
  std::vector<double> distance, intensity, points;
  std::vector<std::int32_t> geometry;
};

KinematicModel model_with_encoder_errors(std::mt19937& rng) {
  KinematicModel m = rtsceres::testing::random_model(rng);
  rtsceres::EncoderError e;
  e.harmonics = {{1, 2e-5, -1e-5}, {2, 5e-6, 3e-6}};
  m.encoders = {e, e};
  return m;
}

TEST(EdmScan, EqualsTheCastOfTheToolPosesRaysOnEveryLayoutAndThreadCount) {
  std::mt19937 rng(11);
  const KinematicModel model = model_with_encoder_errors(rng);
  // Rows and columns that no packet width divides: every strip ends in a partial packet.
  const std::size_t rows = 13, cols = 37, n = rows * cols;
  std::uniform_real_distribution<double> angle(-3.1, 3.1);
  std::vector<double> phi(n), theta(n);
  for (std::size_t i = 0; i < n; ++i) phi[i] = angle(rng), theta[i] = angle(rng);

  // The reference: the EDM ray of each pose (t, z) cast by cast_rays.
  std::vector<double> poses(16 * n), origins(3 * n), directions(3 * n);
  model.tool_poses("edm", phi.data(), theta.data(), n, poses.data());
  for (std::size_t i = 0; i < n; ++i)
    for (int c = 0; c < 3; ++c) origins[3 * i + c] = poses[16 * i + 4 * c + 3], directions[3 * i + c] = poses[16 * i + 4 * c + 2];
  // The panel 20 m along the first pointing's ray, facing it.
  const Eigen::Vector3d axis = Eigen::Vector3d(directions.data()).normalized();
  const Eigen::Vector3d centre = Eigen::Vector3d(origins.data()) + 20.0 * axis;
  const SceneGeometry scene({open_box(), panel(centre, axis)});
  const double reflectivity[2] = {0.8, 0.3};
  std::vector<double> distance(n), barycentric(2 * n), cosine(n);
  std::vector<std::int32_t> geometry(n), primitive(n);
  rtsceres::cast_rays(scene, origins.data(), directions.data(), n,
                      {distance.data(), geometry.data(), primitive.data(), barycentric.data(), cosine.data()}, 1);
  std::size_t misses = 0, on_panel = 0;
  for (std::size_t i = 0; i < n; ++i) misses += geometry[i] < 0, on_panel += geometry[i] == 1;
  ASSERT_GT(misses, 10u);
  ASSERT_GT(on_panel, 5u);

  for (const bool along_rows : {false, true}) {
    for (const int threads : {1, 2}) {
      Scan s(n);
      rtsceres::scan_edm(scene, model, "edm", {phi.data(), theta.data(), rows, cols, along_rows}, reflectivity,
                         s.buffers(), threads);
      for (std::size_t i = 0; i < n; ++i) {
        SCOPED_TRACE(testing::Message() << "pointing " << i << " along_rows " << along_rows << " threads " << threads);
        ASSERT_EQ(s.geometry[i], geometry[i]);
        if (geometry[i] < 0) {
          EXPECT_TRUE(std::isinf(s.distance[i]) && s.distance[i] > 0);
          EXPECT_EQ(s.intensity[i], 0.0);
          EXPECT_TRUE(std::isnan(s.points[3 * i]) && std::isnan(s.points[3 * i + 1]) && std::isnan(s.points[3 * i + 2]));
          continue;
        }
        EXPECT_EQ(s.distance[i], distance[i]);   // the same ray refined on the same triangle
        EXPECT_DOUBLE_EQ(s.intensity[i], reflectivity[geometry[i]] * cosine[i]);
        const Eigen::Vector3d o(origins.data() + 3 * i), z(directions.data() + 3 * i);
        const Eigen::Vector3d p(s.points.data() + 3 * i);
        EXPECT_LT((p - (o + distance[i] * z.normalized())).norm(), kOnSurfaceTolerance);
        if (geometry[i] == 1) {
          EXPECT_NEAR((p - centre).dot(axis), 0.0, kOnSurfaceTolerance);
        } else {
          EXPECT_NEAR(p.cwiseAbs().maxCoeff(), kHalf, kOnSurfaceTolerance);   // on a face of the box
        }
      }
    }
  }
}

TEST(EdmScan, RejectsBadInputBeforeWritingAnything) {
  std::mt19937 rng(5);
  const KinematicModel model = rtsceres::testing::random_model(rng);
  const SceneGeometry scene({open_box()});
  const double reflectivity[1] = {0.5};
  std::vector<double> phi = {0.1, 0.2, 0.3}, theta = {1.0, 1.1, 1.2};
  auto scan = [&](const KinematicModel& m, const std::string& tool, const double* r) {
    Scan s(3);
    try {
      rtsceres::scan_edm(scene, m, tool, {phi.data(), theta.data(), 1, 3}, r, s.buffers(), 1);
    } catch (...) {
      for (std::size_t i = 0; i < 3; ++i) EXPECT_EQ(s.distance[i], -7.0);   // untouched
      throw;
    }
  };
  theta[2] = std::numeric_limits<double>::quiet_NaN();
  EXPECT_THROW(scan(model, "edm", reflectivity), std::invalid_argument);
  theta[2] = 1.2;
  EXPECT_THROW(scan(model, "nope", reflectivity), std::invalid_argument);
  KinematicModel three = model;
  three.joints.push_back(three.joints[0]);
  EXPECT_THROW(scan(three, "edm", reflectivity), std::invalid_argument);
  const double bright[1] = {1.5};
  EXPECT_THROW(scan(model, "edm", bright), std::invalid_argument);
  EXPECT_NO_THROW(scan(model, "edm", reflectivity));
}

TEST(EdmScan, AnEmptyGridWritesNothing) {
  std::mt19937 rng(6);
  const KinematicModel model = rtsceres::testing::random_model(rng);
  const SceneGeometry scene({open_box()});
  const double reflectivity[1] = {0.5};
  Scan s(1);
  rtsceres::scan_edm(scene, model, "edm", {nullptr, nullptr, 0, 5, true}, reflectivity, s.buffers());
  EXPECT_EQ(s.distance[0], -7.0);
}

}  // namespace
