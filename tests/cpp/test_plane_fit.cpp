// Tests of the plane fit (paper eq. 13-21).
#include <cmath>
#include <limits>
#include <random>
#include <stdexcept>

#include <Eigen/Geometry>
#include <gtest/gtest.h>

#include "linear_algebra/jacobi_svd.hpp"
#include "rtsceres/extraction/plane_fit.hpp"

namespace {

using rtsceres::fit_plane;
using rtsceres::PlaneFit;

// Noise-free points are fitted to round-off: errors are a few eps times the conditioning
// (point offset / spread <= ~10 here), so 1e-12 (relative to the point scale) leaves margin.
constexpr double kExactTolerance = 1e-12;
// Orthonormality and determinant of an SVD basis hold to a few eps.
constexpr double kOrthonormalTolerance = 1e-14;

Eigen::Matrix3d random_rotation(std::mt19937_64& rng) {
  std::normal_distribution<double> g;
  return Eigen::Quaterniond(g(rng), g(rng), g(rng), g(rng)).normalized().toRotationMatrix();
}

// N random points on the plane through `origin` with unit normal rotation.col(2).
Eigen::Matrix3Xd plane_points(std::mt19937_64& rng, const Eigen::Matrix3d& rotation,
                              const Eigen::Vector3d& origin, double extent, int n) {
  std::uniform_real_distribution<double> u(-extent, extent);
  Eigen::Matrix3Xd pts(3, n);
  for (int i = 0; i < n; ++i) pts.col(i) = origin + rotation * Eigen::Vector3d(u(rng), u(rng), 0.0);
  return pts;
}

void expect_proper_basis(const PlaneFit& fit) {
  EXPECT_NEAR(fit.basis.determinant(), 1.0, kOrthonormalTolerance);
  EXPECT_LT((fit.basis.transpose() * fit.basis - Eigen::Matrix3d::Identity()).norm(),
            kOrthonormalTolerance);
  EXPECT_EQ(fit.basis.col(2), fit.normal);
  EXPECT_NEAR(fit.normal.norm(), 1.0, kOrthonormalTolerance);
}

TEST(PlaneFit, RecoversKnownNormalForRandomOrientations) {
  std::mt19937_64 rng(20240601);
  std::uniform_real_distribution<double> scale_exp(-3.0, 3.0);
  for (int trial = 0; trial < 200; ++trial) {
    const Eigen::Matrix3d rot = random_rotation(rng);
    const double extent = std::pow(10.0, scale_exp(rng));
    const Eigen::Vector3d origin = extent * Eigen::Vector3d::Random();
    const int n = 3 + trial % 40;
    const Eigen::Matrix3Xd pts = plane_points(rng, rot, origin, extent, n);
    const PlaneFit fit = fit_plane(pts);
    expect_proper_basis(fit);
    const Eigen::Vector3d n_true = rot.col(2);
    EXPECT_LT(n_true.cross(fit.normal).norm(), kExactTolerance) << "trial " << trial;
    EXPECT_LT((fit.centroid - pts.rowwise().mean()).norm(), kExactTolerance * extent);
    EXPECT_LT(fit.rms_distance, kExactTolerance * extent);
    EXPECT_DOUBLE_EQ(fit.scale, (pts.colwise() - fit.centroid).cwiseAbs().maxCoeff());
    // b1, b2 lie in the plane: the projected points reproduce the in-plane distances.
    const Eigen::Matrix3Xd local = fit.basis.transpose() * (pts.colwise() - fit.centroid);
    EXPECT_LT(local.row(2).cwiseAbs().maxCoeff(), kExactTolerance * extent);
  }
}

TEST(PlaneFit, BasisIsProperWhateverTheSvdSign) {
  // Mirror images of the same point set make the SVD return U with det -1 for some of them;
  // the basis must be a rotation in every case.
  std::mt19937_64 rng(7);
  int saw_flipped_input = 0;
  for (int trial = 0; trial < 50; ++trial) {
    Eigen::Matrix3Xd pts = plane_points(rng, random_rotation(rng), Eigen::Vector3d::Zero(), 1.0, 10);
    for (int mirror = 0; mirror < 3; ++mirror) {
      Eigen::Matrix3Xd mirrored = pts;
      mirrored.row(mirror) *= -1.0;
      const PlaneFit fit = fit_plane(mirrored);
      expect_proper_basis(fit);
      const Eigen::JacobiSVD<Eigen::Matrix3Xd> svd(
          (mirrored.colwise() - mirrored.rowwise().mean()).eval(), Eigen::ComputeFullU);
      if (svd.matrixU().determinant() < 0) ++saw_flipped_input;
    }
  }
  EXPECT_GT(saw_flipped_input, 0) << "the det(U) = -1 branch was not exercised";
}

TEST(PlaneFit, RmsDistanceOfSymmetricSlab) {
  // Points at +h and -h above the same in-plane positions: the best plane is the mid-plane and
  // every point is at distance h from it.
  std::mt19937_64 rng(11);
  const Eigen::Matrix3d rot = random_rotation(rng);
  const double h = 1e-3;
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  Eigen::Matrix3Xd pts(3, 40);
  for (int i = 0; i < 20; ++i) {
    const Eigen::Vector3d p(u(rng), u(rng), 0.0);
    pts.col(2 * i) = rot * (p + Eigen::Vector3d(0, 0, h));
    pts.col(2 * i + 1) = rot * (p - Eigen::Vector3d(0, 0, h));
  }
  const PlaneFit fit = fit_plane(pts);
  EXPECT_LT(rot.col(2).cross(fit.normal).norm(), kExactTolerance);
  EXPECT_NEAR(fit.rms_distance, h, kExactTolerance);
}

TEST(PlaneFit, ThreePointsDefineThePlane) {
  Eigen::Matrix3Xd pts(3, 3);
  pts << 1, 0, 0,
         0, 1, 0,
         0, 0, 1;  // columns (1,0,0), (0,1,0), (0,0,1): normal ±(1,1,1)/sqrt(3)
  const PlaneFit fit = fit_plane(pts);
  expect_proper_basis(fit);
  EXPECT_LT(fit.normal.cross(Eigen::Vector3d::Ones().normalized()).norm(), kExactTolerance);
  EXPECT_LT(fit.rms_distance, kExactTolerance);
}

TEST(PlaneFit, RejectsTooFewPoints) {
  for (int n = 0; n < 3; ++n) {
    EXPECT_THROW(fit_plane(Eigen::Matrix3Xd::Random(3, n)), std::invalid_argument) << n;
  }
}

TEST(PlaneFit, RejectsNonFinite) {
  Eigen::Matrix3Xd pts = Eigen::Matrix3Xd::Random(3, 5);
  pts(1, 3) = std::numeric_limits<double>::quiet_NaN();
  EXPECT_THROW(fit_plane(pts), std::invalid_argument);
  pts(1, 3) = std::numeric_limits<double>::infinity();
  EXPECT_THROW(fit_plane(pts), std::invalid_argument);
  pts(1, 3) = -std::numeric_limits<double>::infinity();
  EXPECT_THROW(fit_plane(pts), std::invalid_argument);
}

TEST(PlaneFit, RejectsCoincidentPoints) {
  EXPECT_THROW(fit_plane(Eigen::Matrix3Xd::Zero(3, 5)), std::invalid_argument);
  const Eigen::Vector3d p(1e3, -2e3, 5.5);
  EXPECT_THROW(fit_plane(p.replicate(1, 7)), std::invalid_argument);
}

TEST(PlaneFit, RejectsCollinearPoints) {
  const Eigen::Vector3d q(0.3, -1.2, 2.0), d(0.2, 0.5, -0.7);
  for (double offset : {0.0, 1.0, 1e3}) {
    Eigen::Matrix3Xd pts(3, 6);
    for (int i = 0; i < 6; ++i) pts.col(i) = offset * q + (0.1 * i - 0.25) * d;
    EXPECT_THROW(fit_plane(pts), std::invalid_argument) << "offset " << offset;
  }
  // Two distinct positions only (repeated points) are collinear too.
  Eigen::Matrix3Xd two(3, 4);
  two << 0, 1, 0, 1,
         0, 2, 0, 2,
         0, 3, 0, 3;
  EXPECT_THROW(fit_plane(two), std::invalid_argument);
}

TEST(PlaneFit, RejectsOverflowInsteadOfReturningNaN) {
  Eigen::Matrix3Xd pts(3, 4);
  pts << 1.7e308, -1.7e308, -1.7e308, 0,
         0, 0, 1, 0,
         0, 0, 0, 1;
  EXPECT_THROW(fit_plane(pts), std::invalid_argument);
}

TEST(PlaneFit, TinyAndHugeMagnitudes) {
  Eigen::Matrix3Xd pts(3, 4);
  pts << 1, 0, -1, 0,
         0, 1, 0, -1,
         0, 0, 0, 0;
  for (double scale : {1e-300, 1e300}) {
    const PlaneFit fit = fit_plane(scale * pts);
    EXPECT_NEAR(std::abs(fit.normal.z()), 1.0, kOrthonormalTolerance) << scale;
    EXPECT_LE(fit.rms_distance, kExactTolerance * scale) << scale;
  }
}

TEST(PlaneFit, ErrorMessageSaysWhatToDo) {
  try {
    fit_plane(Eigen::Matrix3Xd::Zero(3, 2));
    FAIL() << "expected std::invalid_argument";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("at least 3 points"), std::string::npos) << e.what();
  }
}

}  // namespace
