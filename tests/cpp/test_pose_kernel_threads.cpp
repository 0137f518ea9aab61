// KinematicModel::tool_poses split over threads: the same poses bit for bit as one thread, for
// every kernel variant, both store policies and both control layouts, against eq. 10 as a plain
// product of 4x4 factors; and the first non-finite control of the batch named, in whichever
// thread's range it lies.
#include <cmath>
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

// As in test_pose_kernel.cpp: the kernel differs from the factor product by FMA contraction only.
constexpr double kRoundOff = 1e-14;

// Split from 2 x 32,768 poses on (kinematic_model.cpp): two or three ranges, the last one ending
// inside a 64-pose block of the kernel.
constexpr std::size_t kSplitPoses = 3 * 32768 + 37;

class KernelScope {
 public:
  explicit KernelScope(const std::string& name) { set_pose_kernel(name); }
  ~KernelScope() { set_pose_kernel("auto"); }
};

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
