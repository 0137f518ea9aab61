// Every instruction-set variant of the two-joint pose kernel this CPU runs, against eq. 10 as a
// plain product of 4x4 factors, at the block boundaries, with both store policies, unaligned
// output and bad controls; and batches split over threads.
#include <cmath>
#include <cstring>
#include <limits>
#include <random>
#include <stdexcept>
#include <string>
#include <vector>

#include <Eigen/Dense>
#include <gtest/gtest.h>

#include "random_models.hpp"
#include "rtsceres/kinematics/kinematic_model.hpp"
#include "rtsceres/kinematics/pose_kernel.hpp"

namespace {

using namespace rtsceres;
using rtsceres::testing::naive_pose;
using rtsceres::testing::random_model;
using RowMajor4 = Eigen::Matrix<double, 4, 4, Eigen::RowMajor>;

// Entries of rigid transforms with 1e-2 m translations: a few roundings of products of O(1)
// terms; the variants differ from the reference (and each other) by FMA contraction only.
constexpr double kRoundOff = 1e-14;

/// Selects a kernel for one test and restores "auto" afterwards, also on failure.
class KernelScope {
 public:
  explicit KernelScope(const std::string& name) { set_pose_kernel(name); }
  ~KernelScope() { set_pose_kernel("auto"); }
};

/// Poses 0..n-1 at random angles, `offset` doubles after a 64-byte boundary.
void check_against_reference(const KinematicModel& m, std::size_t n, PoseStores stores, std::size_t offset,
                             std::mt19937& rng, double angle_range = 7.0) {
  std::uniform_real_distribution<double> ang(-angle_range, angle_range);
  std::vector<double> q(2 * n);
  for (double& x : q) x = ang(rng);
  std::vector<double> storage(16 * n + 16, std::numeric_limits<double>::quiet_NaN());
  double* aligned = storage.data();
  while (reinterpret_cast<std::uintptr_t>(aligned) % 64 != 0) ++aligned;
  double* out = aligned + offset;
  m.tool_poses("cam", q.data(), n, out, stores);
  for (std::size_t i = 0; i < n; ++i) {
    const Eigen::Map<const RowMajor4> got(out + 16 * i);
    const Eigen::Matrix4d expected = naive_pose(m, "cam", q[2 * i], q[2 * i + 1]);
    ASSERT_LT((got.topRows<3>() - expected.topRows<3>()).cwiseAbs().maxCoeff(), kRoundOff)
        << pose_kernel() << ", n = " << n << ", pose " << i << ", offset " << offset;
    for (int c = 0; c < 4; ++c) {
      ASSERT_EQ(got(3, c), c == 3 ? 1.0 : 0.0);
      ASSERT_FALSE(std::signbit(got(3, c))) << "bottom row must be exactly (0, 0, 0, 1), no -0";
    }
  }
  // Nothing before or beyond the n poses is touched.
  for (double* p = storage.data(); p < out; ++p) ASSERT_TRUE(std::isnan(*p));
  for (double* p = out + 16 * n; p < storage.data() + storage.size(); ++p) ASSERT_TRUE(std::isnan(*p));
  // Every store path (cached, streamed from the registers at either alignment or from a scratch
  // block) writes the same bits.
  std::vector<double> cached(16 * n);
  m.tool_poses("cam", q.data(), n, cached.data(), PoseStores::cached);
  for (std::size_t k = 0; k < 16 * n; ++k)
    ASSERT_EQ(std::memcmp(out + k, cached.data() + k, sizeof(double)), 0)
        << pose_kernel() << ", n = " << n << ", value " << k << ", offset " << offset;
}

TEST(PoseKernel, GenericIsAlwaysAvailableAndAutoIsTheBest) {
  const std::vector<std::string> names = available_pose_kernels();
  ASSERT_FALSE(names.empty());
  EXPECT_EQ(names.front(), "generic");
  set_pose_kernel("auto");
  EXPECT_EQ(pose_kernel(), names.back());
}

TEST(PoseKernel, UnknownOrUnsupportedNameThrowsNamingTheChoices) {
  try {
    set_pose_kernel("sse9");
    FAIL() << "expected std::invalid_argument";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("generic"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("auto"), std::string::npos) << e.what();
  }
  EXPECT_EQ(pose_kernel(), available_pose_kernels().back()) << "a failed selection changes nothing";
}

TEST(PoseKernel, EveryVariantMatchesTheFactorProductAtBlockBoundaries) {
  std::mt19937 rng(5);
  for (const std::string& name : available_pose_kernels()) {
    KernelScope scope(name);
    for (int trial = 0; trial < 5; ++trial) {
      const KinematicModel m = random_model(rng);
      // 64 poses per block: empty, partial, exact and one-past blocks.
      for (std::size_t n : {0, 1, 7, 63, 64, 65, 130, 1000})
        for (PoseStores stores : {PoseStores::cached, PoseStores::streaming, PoseStores::automatic})
          for (std::size_t offset : {0, 1, 2, 5}) check_against_reference(m, n, stores, offset, rng);
    }
  }
}

TEST(PoseKernel, EveryVariantHandlesAnglesBeyondTheFastReduction) {
  std::mt19937 rng(6);
  const KinematicModel m = random_model(rng);
  for (const std::string& name : available_pose_kernels()) {
    KernelScope scope(name);
    // |q| up to 1e7 rad: the libm branch of the sines and cosines. The reference's own
    // reduction differs by ~|q| eps, so compare at that scale.
    std::uniform_real_distribution<double> ang(-1e7, 1e7);
    const std::size_t n = 100;
    std::vector<double> q(2 * n), out(16 * n);
    for (double& x : q) x = ang(rng);
    m.tool_poses("edm", q.data(), n, out.data());
    for (std::size_t i = 0; i < n; ++i) {
      const Eigen::Map<const RowMajor4> got(out.data() + 16 * i);
      EXPECT_LT((got - naive_pose(m, "edm", q[2 * i], q[2 * i + 1])).cwiseAbs().maxCoeff(), 1e7 * 1e-15) << name;
    }
  }
}

TEST(PoseKernel, SeparateJointArraysEqualInterleavedControls) {
  std::mt19937 rng(7);
  const KinematicModel m = random_model(rng);
  std::uniform_real_distribution<double> ang(-7.0, 7.0);
  const std::size_t n = 200;
  std::vector<double> q(2 * n), phi(n), theta(n), a(16 * n), b(16 * n);
  for (std::size_t i = 0; i < n; ++i) q[2 * i] = phi[i] = ang(rng), q[2 * i + 1] = theta[i] = ang(rng);
  for (const std::string& name : available_pose_kernels()) {
    KernelScope scope(name);
    m.tool_poses("edm", q.data(), n, a.data());
    m.tool_poses("edm", phi.data(), theta.data(), n, b.data());
    EXPECT_EQ(a, b) << name;
  }
  KinematicModel three = m;
  three.joints.push_back(three.joints.back());
  EXPECT_THROW(three.tool_poses("edm", phi.data(), theta.data(), n, b.data()), std::invalid_argument);
}

TEST(PoseKernel, NonFiniteControlNamesPoseAndJoint) {
  std::mt19937 rng(8);
  const KinematicModel m = random_model(rng);
  const std::size_t n = 300;
  for (const std::string& name : available_pose_kernels()) {
    KernelScope scope(name);
    for (std::size_t bad : {0, 63, 64, 70, 299})
      for (int joint : {1, 2})
        for (double value : {std::numeric_limits<double>::quiet_NaN(), std::numeric_limits<double>::infinity(),
                             -std::numeric_limits<double>::infinity()}) {
          std::vector<double> q(2 * n, 0.5), out(16 * n);
          q[2 * bad + (joint - 1)] = value;
          try {
            m.tool_poses("edm", q.data(), n, out.data());
            FAIL() << name << ": expected std::invalid_argument for pose " << bad;
          } catch (const std::invalid_argument& e) {
            const std::string expected =
                "control angle " + std::to_string(joint) + " of pose " + std::to_string(bad) + " is NaN or Inf";
            EXPECT_NE(std::string(e.what()).find(expected), std::string::npos) << name << ": " << e.what();
          }
        }
  }
}

// KinematicModel::tool_poses split over threads: the same poses bit for bit as one thread, for
// every kernel variant, both store policies and both control layouts; and the first non-finite
// control of the batch named, in whichever thread's range it lies.

// Split from 2 x 32,768 poses on (kinematic_model.cpp): two or three ranges, the last one ending
// inside a 64-pose block of the kernel.
constexpr std::size_t kSplitPoses = 3 * 32768 + 37;

TEST(PoseKernelThreads, EveryThreadCountGivesTheSameBits) {
  std::mt19937 rng(31);
  const KinematicModel m = random_model(rng);
  std::uniform_real_distribution<double> ang(-7.0, 7.0);
  const std::size_t n = kSplitPoses;
  std::vector<double> q(2 * n), phi(n), theta(n);
  for (std::size_t i = 0; i < n; ++i) q[2 * i] = phi[i] = ang(rng), q[2 * i + 1] = theta[i] = ang(rng);
  for (const std::string& name : available_pose_kernels()) {
    KernelScope scope(name);
    std::vector<double> one(16 * n);
    m.tool_poses("cam", q.data(), n, one.data(), PoseStores::cached, 1);
    for (std::size_t i = 0; i < n; i += 97) {
      const Eigen::Map<const RowMajor4> got(one.data() + 16 * i);
      ASSERT_LT((got - naive_pose(m, "cam", q[2 * i], q[2 * i + 1])).cwiseAbs().maxCoeff(), kRoundOff) << name << i;
    }
    for (int threads : {2, 3, 0, -1})
      for (PoseStores stores : {PoseStores::cached, PoseStores::streaming, PoseStores::automatic}) {
        std::vector<double> interleaved(16 * n, std::numeric_limits<double>::quiet_NaN()), split(interleaved);
        m.tool_poses("cam", q.data(), n, interleaved.data(), stores, threads);
        m.tool_poses("cam", phi.data(), theta.data(), n, split.data(), stores, threads);
        EXPECT_EQ(interleaved, one) << name << ", " << threads << " threads";
        EXPECT_EQ(split, one) << name << ", " << threads << " threads";
      }
  }
}

TEST(PoseKernelThreads, TheFirstNonFiniteControlOfTheBatchIsNamed) {
  std::mt19937 rng(32);
  const KinematicModel m = random_model(rng);
  const std::size_t n = kSplitPoses;
  for (std::size_t bad : {std::size_t{0}, std::size_t{32767}, std::size_t{49152}, std::size_t{65600}, n - 1})
    for (int joint : {1, 2})
      for (int threads : {1, 2, 3}) {
        std::vector<double> q(2 * n, 0.5), out(16 * n);
        q[2 * bad + (joint - 1)] = std::numeric_limits<double>::quiet_NaN();
        for (std::size_t later = bad + 1; later < n; later += 20000)  // in other threads' ranges
          q[2 * later] = std::numeric_limits<double>::infinity();
        try {
          m.tool_poses("edm", q.data(), n, out.data(), PoseStores::automatic, threads);
          FAIL() << "expected std::invalid_argument for pose " << bad;
        } catch (const std::invalid_argument& e) {
          const std::string expected =
              "control angle " + std::to_string(joint) + " of pose " + std::to_string(bad) + " is NaN or Inf";
          EXPECT_NE(std::string(e.what()).find(expected), std::string::npos) << threads << ": " << e.what();
        }
      }
}

}  // namespace
