#include "rtsceres/kinematics/kinematic_model.hpp"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <optional>
#include <system_error>
#include <thread>
#include <vector>

#include <Eigen/Dense>
#include <Eigen/StdVector>

#include "kinematics/sincos.hpp"
#include "kinematics/two_joint_kernel.hpp"
#include "rtsceres/errors.hpp"
#include "rtsceres/kinematics/transforms.hpp"

namespace rtsceres {
namespace {

using Affine34 = Eigen::Matrix<double, 3, 4>;

/// The chain of eq. 10 with its constant parts composed once:
/// M(q) = C_0 Rz(q_1) C_1 Rz(q_2) ... Rz(q_J) C_J, where (folding each gamma offset into the
/// factor on its left, since Rz(q + o) = Rz(o) Rz(q))
///   C_0 = M_B Tz(d_1) Rz(o_1),  C_k = Tx(a_k) Rx(alpha_k) Tz(d_{k+1}) Rz(o_{k+1}),
///   C_J = Tx(a_J) Rx(alpha_J) M_T.
class Chain {
 public:
  Chain(const KinematicModel& model, const Eigen::Matrix4d& tool) {
    const auto& joints = model.joints;
    const std::size_t J = joints.size();
    Eigen::Matrix4d left = model.base * Tz(joints[0].d) * Rz(joints[0].gamma_offset);
    factors_.push_back(left.topRows<3>());
    for (std::size_t k = 0; k < J; ++k) {
      Eigen::Matrix4d c = Tx(joints[k].a) * Rx(joints[k].alpha);
      c = k + 1 < J ? Eigen::Matrix4d(c * Tz(joints[k + 1].d) * Rz(joints[k + 1].gamma_offset))
                    : Eigen::Matrix4d(c * tool);
      factors_.push_back(c.topRows<3>());
    }
  }

  std::size_t dof() const { return factors_.size() - 1; }

  /// Top 3 rows of M(q), composed left to right, from cs = (cos q_1, sin q_1, cos q_2, ...).
  Affine34 pose(const double* cs) const {
    Affine34 P = factors_[0];
    for (std::size_t k = 0; k < dof(); ++k) advance(P, k, cs);
    return P;
  }

  /// The point x = M(q) [local; 1] and its derivatives dx/dq_k = z_k x (x - o_k), k = 1 .. dof,
  /// with z_k, o_k the axis and origin of the frame that Rz(q_k) turns (the columns of
  /// `jacobian`, 3 x dof); cs as for pose().
  Eigen::Vector3d point_jacobian(const double* cs, const Eigen::Vector3d& local, Eigen::Matrix3Xd& jacobian) const {
    Eigen::Matrix3Xd axes(3, dof()), origins(3, dof());
    Affine34 P = factors_[0];
    for (std::size_t k = 0; k < dof(); ++k) {
      axes.col(k) = P.col(2);
      origins.col(k) = P.col(3);
      advance(P, k, cs);
    }
    const Eigen::Vector3d x = P.leftCols<3>() * local + P.col(3);
    jacobian.resize(3, dof());
    for (std::size_t k = 0; k < dof(); ++k)
      jacobian.col(k) = Eigen::Vector3d(axes.col(k)).cross(x - origins.col(k));
    return x;
  }

  /// M(q) [x; 1], evaluated right to left as matrix-vector products; cs as for pose().
  Eigen::Vector3d point(const double* cs, const Eigen::Vector3d& x) const {
    Eigen::Vector3d v = x;
    for (std::size_t k = dof(); k > 0; --k) {
      const Affine34& C = factors_[k];
      v = C.leftCols<3>() * v + C.col(3);
      const double c = cs[2 * (k - 1)], s = cs[2 * (k - 1) + 1];
      const double vx = c * v.x() - s * v.y();
      v.y() = s * v.x() + c * v.y();
      v.x() = vx;
    }
    return factors_[0].leftCols<3>() * v + factors_[0].col(3);
  }

 private:
  /// P <- P Rz(q_k) C_k.
  void advance(Affine34& P, std::size_t k, const double* cs) const {
    const double c = cs[2 * k], s = cs[2 * k + 1];
    // P <- P Rz(q_k): only columns 0 and 1 change.
    const Eigen::Vector3d x = P.col(0), y = P.col(1);
    P.col(0) = c * x + s * y;
    P.col(1) = c * y - s * x;
    // P <- P C_k for affine 3x4 blocks.
    const Affine34& C = factors_[k + 1];
    Affine34 next;
    next.leftCols<3>().noalias() = P.leftCols<3>() * C.leftCols<3>();
    next.col(3).noalias() = P.leftCols<3>() * C.col(3);
    next.col(3) += P.col(3);
    P = next;
  }

  std::vector<Affine34, Eigen::aligned_allocator<Affine34>> factors_;
};

/// Chain(model, tool), remembered per thread for the last base, joints and tool seen (compared
/// bit for bit, so any change recomputes), as memo_two_joint_weights below: one point at a time
/// then skips composing the factors. For leaf use only: the next call on this thread may
/// replace what the reference shows.
const Chain& memo_chain(const KinematicModel& model, const Eigen::Matrix4d& tool) {
  struct Memo {
    Eigen::Matrix4d base, tool;
    std::vector<DHJoint> joints;
    std::optional<Chain> chain;
  };
  thread_local Memo memo;
  const auto same = [](const auto& a, const auto& b) { return std::memcmp(&a, &b, sizeof a) == 0; };
  const bool same_joints =
      memo.joints.size() == model.joints.size() &&
      (model.joints.empty() ||
       std::memcmp(memo.joints.data(), model.joints.data(), model.joints.size() * sizeof(DHJoint)) == 0);
  if (!(memo.chain && same_joints && same(memo.base, model.base) && same(memo.tool, tool))) {
    memo.chain.reset();  // stays so if the computation throws
    memo.base = model.base;
    memo.tool = tool;
    memo.joints = model.joints;
    memo.chain.emplace(model, tool);
  }
  return *memo.chain;
}

/// Control vectors in blocks, with the cosines and sines of every control computed for a whole
/// block at once (vectorised), so that the per-pose work is products only and nothing is allocated
/// per pose. `body(i, cs)` is called for every pose i with cs = (cos q_i1, sin q_i1, ...).
template <typename Body>
void for_each_pose(const double* controls, std::size_t n, std::size_t dof, Body&& body) {
  // Blocks of at most 256 poses, no larger than the batch: a call of one pose then allocates
  // (and zeroes) a few doubles, not 10 KB.
  const std::size_t kBlock = std::min<std::size_t>(256, n);
  std::vector<double> angles(kBlock), sines(kBlock * dof), cosines(kBlock * dof), cs(2 * dof);
  for (std::size_t start = 0; start < n; start += kBlock) {
    const std::size_t count = std::min(kBlock, n - start);
    for (std::size_t k = 0; k < dof; ++k) {
      for (std::size_t i = 0; i < count; ++i) angles[i] = controls[(start + i) * dof + k];
      detail::sincos_block(angles.data(), count, sines.data() + k * kBlock, cosines.data() + k * kBlock);
    }
    for (std::size_t i = 0; i < count; ++i) {
      for (std::size_t k = 0; k < dof; ++k) {
        cs[2 * k] = cosines[k * kBlock + i];
        cs[2 * k + 1] = sines[k * kBlock + i];
      }
      body(start + i, cs.data());
    }
  }
}

/// The weights of the two-joint pose kernel (two_joint_kernel.hpp): with
/// Rz(q) = cos q Z_c + sin q Z_s + Z_1 (Z_c = diag(1, 1, 0, 0), Z_s the 90-degree generator of the
/// xy block, Z_1 = diag(0, 0, 1, 1)), M(q) = C_0 Rz(q_1) C_1 Rz(q_2) C_2 is
/// sum_ab u_a v_b W_ab, u = (cos q_1, sin q_1, 1), v = (cos q_2, sin q_2, 1),
/// W_ab = C_0 Z_a C_1 Z_b C_2: 108 multiply-adds per pose instead of two 4x4 products per joint.
detail::TwoJointWeights two_joint_weights(const KinematicModel& model, const Eigen::Matrix4d& tool) {
  const auto& j = model.joints;
  const Eigen::Matrix4d C0 = model.base * Tz(j[0].d) * Rz(j[0].gamma_offset);
  const Eigen::Matrix4d C1 = Tx(j[0].a) * Rx(j[0].alpha) * Tz(j[1].d) * Rz(j[1].gamma_offset);
  const Eigen::Matrix4d C2 = Tx(j[1].a) * Rx(j[1].alpha) * tool;
  // Z_a M keeps or swaps rows of M (Z_0 = diag(1, 1, 0, 0), Z_1 = [[0, -1], [1, 0]] on rows 0-1,
  // Z_2 = diag(0, 0, 1, 1)), so L_a = C_0 (Z_a C_1) and R_b = Z_b C_2 cost no products, and
  // W_ab = L_a R_b takes 12 products instead of four for each of the 9 (this runs on every call,
  // which for one pose is most of the call's arithmetic).
  const auto z_times = [](int a, const Eigen::Matrix4d& M) {
    Eigen::Matrix4d out = Eigen::Matrix4d::Zero();
    if (a == 0) out.topRows<2>() = M.topRows<2>();
    if (a == 1) out.row(0) = -M.row(1), out.row(1) = M.row(0);
    if (a == 2) out.bottomRows<2>() = M.bottomRows<2>();
    return out;
  };
  Eigen::Matrix<double, 3, 4> L[3];
  Eigen::Matrix4d R[3];
  for (int a = 0; a < 3; ++a) {
    L[a] = C0.topRows<3>() * z_times(a, C1);
    R[a] = z_times(a, C2);
  }
  detail::TwoJointWeights weights{};
  for (int a = 0; a < 3; ++a)
    for (int b = 0; b < 3; ++b) {
      const Eigen::Matrix<double, 3, 4> W = L[a] * R[b];
      for (int r = 0; r < 3; ++r)
        for (int c = 0; c < 4; ++c) weights.w[3 * a + b][4 * r + c] = W(r, c);
    }
  for (int a = 0; a < 3; ++a)
    for (int r = 0; r < 3; ++r) {
      const Eigen::RowVector4d K = L[a](r, 2) * C2.row(2) + L[a](r, 3) * C2.row(3);
      for (int c = 0; c < 4; ++c) weights.k[3 * a + r][c] = K(c);
      weights.l01[a][r][0] = L[a](r, 0);
      weights.l01[a][r][1] = L[a](r, 1);
    }
  for (int k = 0; k < 2; ++k)
    for (int c = 0; c < 4; ++c) weights.c2[k][c] = C2(k, c);
  return weights;
}

/// The smallest share of a batch worth a thread of its own: 4 MB of poses, ~0.3 ms of kernel.
constexpr std::size_t kMinPosesPerThread = std::size_t{1} << 15;
/// Thread ranges start at multiples of this many poses (the kernel's blocks are 64 poses).
constexpr std::size_t kPoseRangeQuantum = 64;

bool streams(PoseStores stores, std::size_t n) {
  return stores == PoseStores::streaming ||
         (stores == PoseStores::automatic && n > kStreamingThresholdBytes / (16 * sizeof(double)));
}

[[noreturn]] void throw_bad_control(std::size_t pose, int joint) {
  throw std::invalid_argument("control angle " + std::to_string(joint) + " of pose " + std::to_string(pose) +
                              " is NaN or Inf; pass finite angles in radians");
}

void require_controls(const double* controls, std::size_t count, std::size_t dof) {
  for (std::size_t i = 0; i < count; ++i)
    if (!std::isfinite(controls[i]))
      throw_bad_control(i / dof, static_cast<int>(i % dof) + 1);
}

/// `controls` (n x dof readings, finite) as true angles: the pointer itself without encoder
/// errors, else `buffer` filled with them.
const double* true_angles(const KinematicModel& model, const double* controls, std::size_t n,
                          std::vector<double>& buffer) {
  if (!model.has_encoder_errors()) return controls;
  buffer.resize(n * model.dof());
  model.true_controls(controls, n, buffer.data());
  return buffer.data();
}

/// The threads that `threads` asks for (<= 0: one per hardware thread) for a batch of n poses:
/// at most one per kMinPosesPerThread poses, since starting a thread (tens of microseconds)
/// must stay small against its share of the batch.
unsigned pose_threads(int threads, std::size_t n) {
  if (n < 2 * kMinPosesPerThread || threads == 1) return 1;
  static const unsigned hardware = std::max(1u, std::thread::hardware_concurrency());  // reads /sys: once
  const unsigned wanted = threads > 0 ? static_cast<unsigned>(threads) : hardware;
  return static_cast<unsigned>(std::min<std::size_t>(wanted, std::max<std::size_t>(1, n / kMinPosesPerThread)));
}

/// two_joint_weights of the model's base, joints and `tool`, remembered per thread for the last
/// such parts: calls that repeat a model (one pose at a time, say) skip composing the constant
/// factors (the 4x4 products and the sines and cosines of the DH constants), which for one pose
/// cost more than the pose. The parts are compared bit for bit, so any change recomputes.
const detail::TwoJointWeights& memo_two_joint_weights(const KinematicModel& model, const Eigen::Matrix4d& tool) {
  struct Memo {
    bool valid = false;
    Eigen::Matrix4d base, tool;
    DHJoint joints[2];
    detail::TwoJointWeights weights;
  };
  thread_local Memo memo;
  const auto same = [](const auto& a, const auto& b) { return std::memcmp(&a, &b, sizeof a) == 0; };
  if (!(memo.valid && same(memo.base, model.base) && same(memo.tool, tool) && same(memo.joints[0], model.joints[0]) &&
        same(memo.joints[1], model.joints[1]))) {
    memo.valid = false;  // stays so if the computation throws
    memo.weights = two_joint_weights(model, tool);
    memo.base = model.base;
    memo.tool = tool;
    memo.joints[0] = model.joints[0];
    memo.joints[1] = model.joints[1];
    memo.valid = true;
  }
  return memo.weights;
}

/// The EDM points t + d z of n poses of a two-joint chain (controls n x 2, true angles, finite;
/// distances true): the poses by the batched kernel of tool_poses, a block at a time into a buffer
/// that stays in L1, then each point from the pose's translation t and third column z -- the
/// products and sums of Chain::point on (0, 0, d), several times faster than composing the
/// chain point by point.
void edm_points_two_joint(const detail::TwoJointWeights& weights, const double* controls, const double* distance,
                          std::size_t n, double* out) {
  const detail::TwoJointKernel kernel = detail::selected_two_joint_kernel();
  constexpr std::size_t kBlock = 64;
  alignas(64) double poses[16 * kBlock];
  for (std::size_t begin = 0; begin < n; begin += kBlock) {
    const std::size_t m = std::min(kBlock, n - begin);
    kernel(weights, detail::TwoJointBatch{controls + 2 * begin, controls + 2 * begin + 1, 2, m, poses, false});
    for (std::size_t i = 0; i < m; ++i) {
      const double* pose = poses + 16 * i;
      const double d = distance[begin + i];
      double* point = out + 3 * (begin + i);
      for (int r = 0; r < 3; ++r) point[r] = pose[4 * r + 2] * d + pose[4 * r + 3];
    }
  }
}

/// The two-joint kernel on pose i = (q1[i * stride], q2[i * stride]); the model is validated.
/// Large batches are split into contiguous ranges, one per thread: every pose is computed by the
/// same kernel from its own angles alone, so the result does not depend on the thread count.
void two_joint_poses(const KinematicModel& model, const std::string& tool, const double* q1, const double* q2,
                     std::size_t stride, std::size_t n, double* out, PoseStores stores, int threads) {
  const detail::TwoJointWeights& weights = memo_two_joint_weights(model, model.tool(tool));
  const detail::TwoJointKernel kernel = detail::selected_two_joint_kernel();
  const bool streaming = streams(stores, n);
  const unsigned n_threads = pose_threads(threads, n);
  std::size_t done = n;
  if (n_threads <= 1) {
    done = kernel(weights, detail::TwoJointBatch{q1, q2, stride, n, out, streaming});
  } else {
    // Ranges of whole kernel blocks; each thread reports the first bad pose of its own range, and
    // the first of those is the first of the batch, as with one thread.
    const std::size_t per_thread = (n / n_threads + kPoseRangeQuantum - 1) / kPoseRangeQuantum * kPoseRangeQuantum;
    std::vector<std::size_t> first_bad(n_threads, n);
    auto work = [&](unsigned t) {
      const std::size_t begin = std::min(n, t * per_thread);
      const std::size_t count = t + 1 == n_threads ? n - begin : std::min(per_thread, n - begin);
      const detail::TwoJointBatch batch{q1 + begin * stride, q2 + begin * stride, stride, count, out + 16 * begin,
                                        streaming};
      const std::size_t k = kernel(weights, batch);
      if (k != count) first_bad[t] = begin + k;
    };
    std::vector<std::thread> workers;
    workers.reserve(n_threads - 1);
    unsigned started = 1;
    try {
      for (; started < n_threads; ++started) workers.emplace_back(work, started);
    } catch (const std::system_error&) {
      // No more threads to be had: the calling thread computes the ranges not handed out.
    }
    work(0);
    for (unsigned t = started; t < n_threads; ++t) work(t);
    for (std::thread& w : workers) w.join();
    done = *std::min_element(first_bad.begin(), first_bad.end());
  }
  if (done != n) throw_bad_control(done, std::isfinite(q1[done * stride]) ? 2 : 1);
}

}  // namespace

void KinematicModel::validate() const {
  // Called on every batched call: the checks are cheap, the messages are built only on failure.
  if (joints.empty()) throw std::invalid_argument("a kinematic model needs at least one joint");
  if (!is_rigid(base)) require_rigid(base, "base transform");
  for (std::size_t i = 0; i < joints.size(); ++i) {
    const DHJoint& j = joints[i];
    if (!(std::isfinite(j.d) && std::isfinite(j.gamma_offset) && std::isfinite(j.a) && std::isfinite(j.alpha)))
      throw std::invalid_argument("DH parameters of joint " + std::to_string(i + 1) + " contain NaN or Inf");
  }
  for (const auto& [name, T] : tools) {
    if (name.empty()) throw std::invalid_argument("tool names must not be empty");
    if (!is_rigid(T)) require_rigid(T, "tool transform '" + name + "'");
  }
  for (const auto& [name, intrinsics] : cameras) {
    if (tools.count(name) != 1)
      throw std::invalid_argument("camera intrinsics '" + name + "' belong to no tool; add a tool named '" + name +
                                  "' or rename the camera");
    intrinsics.validate();
  }
  if (!encoders.empty()) {
    if (encoders.size() != joints.size())
      throw std::invalid_argument("the model has " + std::to_string(joints.size()) + " joints but " +
                                  std::to_string(encoders.size()) +
                                  " encoder errors; give one per joint (or none)");
    for (std::size_t i = 0; i < encoders.size(); ++i) encoders[i].validate("joint " + std::to_string(i + 1));
  }
  edm.validate();
}

bool KinematicModel::has_encoder_errors() const {
  for (const auto& e : encoders)
    if (!e.is_zero()) return true;
  return false;
}

void KinematicModel::true_controls(const double* readings, std::size_t n, double* out) const {
  const std::size_t J = dof();
  if (encoders.empty()) {
    if (out != readings) std::copy(readings, readings + n * J, out);
    return;
  }
  for (std::size_t k = 0; k < J; ++k) encoders[k].true_angles(readings + k, n, out + k, J);
}

void KinematicModel::control_readings(const double* true_angles, std::size_t n, double* out) const {
  const std::size_t J = dof();
  for (std::size_t i = 0; i < n * J; ++i)
    out[i] = encoders.empty() ? true_angles[i] : encoders[i % J].reading(true_angles[i]);
}

const Eigen::Matrix4d& KinematicModel::tool(const std::string& name) const {
  const auto it = tools.find(name);
  if (it == tools.end()) {
    std::string known;
    for (const auto& entry : tools) known += (known.empty() ? "" : ", ") + entry.first;
    throw std::invalid_argument("unknown tool '" + name + "'; this model has tools: " +
                                (known.empty() ? std::string("(none)") : known));
  }
  return it->second;
}

const CameraIntrinsics& KinematicModel::camera(const std::string& name) const {
  tool(name);
  const auto it = cameras.find(name);
  // The message only on failure: the refinement asks once per pixel observation.
  if (it == cameras.end())
    require(false, "tool '" + name + "' has no camera intrinsics; back-projection needs a camera tool");
  return it->second;
}

namespace {

Eigen::Matrix4d to_matrix(const Affine34& P) {
  Eigen::Matrix4d M = Eigen::Matrix4d::Identity();
  M.topRows<3>() = P;
  return M;
}

/// cos/sin pairs of one control vector, for the single-pose calls.
std::vector<double> trig(const double* controls, std::size_t dof) {
  std::vector<double> cs(2 * dof);
  for (std::size_t k = 0; k < dof; ++k) {
    cs[2 * k] = std::cos(controls[k]);
    cs[2 * k + 1] = std::sin(controls[k]);
  }
  return cs;
}

void require_finite_points(const double* local, std::size_t n) {
  for (std::size_t i = 0; i < 3 * n; ++i)
    if (!std::isfinite(local[i]))
      throw std::invalid_argument("tool-frame point " + std::to_string(i / 3) + " contains NaN or Inf");
}

}  // namespace

Eigen::Matrix4d KinematicModel::flange_pose(const double* controls) const {
  validate();
  require_controls(controls, dof(), dof());
  std::vector<double> buffer;
  controls = true_angles(*this, controls, 1, buffer);
  return to_matrix(Chain(*this, Eigen::Matrix4d::Identity()).pose(trig(controls, dof()).data()));
}

Eigen::Matrix4d KinematicModel::tool_pose(const std::string& name, const double* controls) const {
  validate();
  require_controls(controls, dof(), dof());
  std::vector<double> buffer;
  controls = true_angles(*this, controls, 1, buffer);
  return to_matrix(Chain(*this, tool(name)).pose(trig(controls, dof()).data()));
}

void KinematicModel::tool_poses(const std::string& name, const double* controls, std::size_t n, double* out,
                                PoseStores stores, int threads) const {
  validate();
  std::vector<double> buffer;
  if (has_encoder_errors()) {
    require_controls(controls, n * dof(), dof());
    controls = true_angles(*this, controls, n, buffer);
  }
  if (dof() == 2) {
    two_joint_poses(*this, name, controls, controls + 1, 2, n, out, stores, threads);  // checks the controls
    return;
  }
  require_controls(controls, n * dof(), dof());
  const Chain& chain = memo_chain(*this, tool(name));
  for_each_pose(controls, n, dof(), [&](std::size_t i, const double* cs) {
    const Affine34 P = chain.pose(cs);
    double* o = out + 16 * i;
    for (int r = 0; r < 3; ++r)
      for (int c = 0; c < 4; ++c) o[4 * r + c] = P(r, c);
    o[12] = 0.0;
    o[13] = 0.0;
    o[14] = 0.0;
    o[15] = 1.0;
  });
}

void KinematicModel::tool_poses(const std::string& name, const double* q1, const double* q2, std::size_t n,
                                double* out, PoseStores stores, int threads) const {
  validate();
  if (dof() != 2)
    throw std::invalid_argument("tool_poses with one array per joint needs a 2-joint model; this model has " +
                                std::to_string(dof()) + " joints");
  if (has_encoder_errors()) {
    std::vector<double> buffer(2 * n);
    for (std::size_t i = 0; i < n; ++i) {
      buffer[2 * i] = q1[i];
      buffer[2 * i + 1] = q2[i];
    }
    require_controls(buffer.data(), 2 * n, 2);
    true_controls(buffer.data(), n, buffer.data());
    two_joint_poses(*this, name, buffer.data(), buffer.data() + 1, 2, n, out, stores, threads);
    return;
  }
  two_joint_poses(*this, name, q1, q2, 1, n, out, stores, threads);
}

void KinematicModel::tool_points(const std::string& name, const double* controls, const double* local,
                                 std::size_t n, double* out) const {
  validate();
  require_controls(controls, n * dof(), dof());
  require_finite_points(local, n);
  std::vector<double> buffer;
  controls = true_angles(*this, controls, n, buffer);
  const Chain& chain = memo_chain(*this, tool(name));
  for_each_pose(controls, n, dof(), [&](std::size_t i, const double* cs) {
    const Eigen::Vector3d x(local[3 * i], local[3 * i + 1], local[3 * i + 2]);
    Eigen::Map<Eigen::Vector3d>(out + 3 * i) = chain.point(cs, x);
  });
}

void KinematicModel::point_control_jacobians(const std::string& name, const double* controls, const double* local,
                                             std::size_t n, double* out) const {
  validate();
  require_controls(controls, n * dof(), dof());
  require_finite_points(local, n);
  std::vector<double> buffer;
  const double* psi = true_angles(*this, controls, n, buffer);
  const bool readings = has_encoder_errors();
  const Chain& chain = memo_chain(*this, tool(name));
  const std::size_t J = dof();
  Eigen::Matrix3Xd jacobian(3, J);
  for_each_pose(psi, n, J, [&](std::size_t i, const double* cs) {
    chain.point_jacobian(cs, Eigen::Vector3d(local[3 * i], local[3 * i + 1], local[3 * i + 2]), jacobian);
    // readings q = psi + e(psi): d/dq = d/dpsi / (1 + e'(psi))
    if (readings)
      for (std::size_t k = 0; k < J; ++k) jacobian.col(k) /= 1.0 + encoders[k].slope(psi[J * i + k]);
    Eigen::Map<Eigen::Matrix<double, 3, Eigen::Dynamic, Eigen::RowMajor>>(out + 3 * J * i, 3, J) = jacobian;
  });
}

void KinematicModel::edm_points(const std::string& name, const double* controls, const double* distance,
                                std::size_t n, double* out) const {
  validate();
  require_controls(controls, n * dof(), dof());
  for (std::size_t i = 0; i < n; ++i)
    if (!std::isfinite(distance[i]))
      throw std::invalid_argument("distance " + std::to_string(i) + " is NaN or Inf; pass metres");
  std::vector<double> buffer;
  controls = true_angles(*this, controls, n, buffer);
  std::vector<double> true_distance;
  if (!edm.is_zero()) {
    true_distance.resize(n);
    edm.true_distances(distance, n, true_distance.data());
    distance = true_distance.data();
  }
  if (dof() == 2) {
    edm_points_two_joint(memo_two_joint_weights(*this, tool(name)), controls, distance, n, out);
    return;
  }
  const Chain& chain = memo_chain(*this, tool(name));
  for_each_pose(controls, n, dof(), [&](std::size_t i, const double* cs) {
    Eigen::Map<Eigen::Vector3d>(out + 3 * i) = chain.point(cs, Eigen::Vector3d(0.0, 0.0, distance[i]));
  });
}

void KinematicModel::backproject(const std::string& name, const double* controls, const double* pixels,
                                 const double* distance, std::size_t n, double* out) const {
  validate();
  require_controls(controls, n * dof(), dof());
  for (std::size_t i = 0; i < n; ++i)
    if (!(std::isfinite(pixels[2 * i]) && std::isfinite(pixels[2 * i + 1]) && std::isfinite(distance[i])))
      throw std::invalid_argument("pixel or ray length " + std::to_string(i) +
                                  " is NaN or Inf; pass finite pixels and metres");
  const CameraIntrinsics& intrinsics = camera(name);
  std::vector<double> buffer;
  controls = true_angles(*this, controls, n, buffer);
  const Chain& chain = memo_chain(*this, tool(name));
  for_each_pose(controls, n, dof(), [&](std::size_t i, const double* cs) {
    const Eigen::Vector3d local = distance[i] * intrinsics.ray(pixels[2 * i], pixels[2 * i + 1]);
    Eigen::Map<Eigen::Vector3d>(out + 3 * i) = chain.point(cs, local);
  });
}

}  // namespace rtsceres
