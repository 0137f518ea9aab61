#include "rtsceres/kinematic_model.hpp"

#include <cmath>

#include <Eigen/Dense>
#include <Eigen/StdVector>

#include "rtsceres/errors.hpp"
#include "rtsceres/transforms.hpp"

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

  /// Top 3 rows of M(q), composed left to right.
  Affine34 pose(const double* q) const {
    Affine34 P = factors_[0];
    for (std::size_t k = 0; k < dof(); ++k) {
      const double c = std::cos(q[k]), s = std::sin(q[k]);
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
    return P;
  }

  /// M(q) [x; 1], evaluated right to left as matrix-vector products.
  Eigen::Vector3d point(const double* q, const Eigen::Vector3d& x) const {
    Eigen::Vector3d v = x;
    for (std::size_t k = dof(); k > 0; --k) {
      const Affine34& C = factors_[k];
      v = C.leftCols<3>() * v + C.col(3);
      const double c = std::cos(q[k - 1]), s = std::sin(q[k - 1]);
      const double vx = c * v.x() - s * v.y();
      v.y() = s * v.x() + c * v.y();
      v.x() = vx;
    }
    return factors_[0].leftCols<3>() * v + factors_[0].col(3);
  }

 private:
  std::vector<Affine34, Eigen::aligned_allocator<Affine34>> factors_;
};

void require_controls(const double* controls, std::size_t count, std::size_t dof) {
  for (std::size_t i = 0; i < count; ++i)
    if (!std::isfinite(controls[i]))
      throw std::invalid_argument("control angle " + std::to_string(i % dof + 1) + " of pose " + std::to_string(i / dof) +
                                  " is NaN or Inf; pass finite angles in radians");
}

}  // namespace

void KinematicModel::validate() const {
  require(!joints.empty(), "a kinematic model needs at least one joint");
  require_rigid(base, "base transform");
  for (std::size_t i = 0; i < joints.size(); ++i) {
    const DHJoint& j = joints[i];
    require(std::isfinite(j.d) && std::isfinite(j.gamma_offset) && std::isfinite(j.a) && std::isfinite(j.alpha),
            "DH parameters of joint " + std::to_string(i + 1) + " contain NaN or Inf");
  }
  for (const auto& [name, T] : tools) {
    require(!name.empty(), "tool names must not be empty");
    require_rigid(T, "tool transform '" + name + "'");
  }
  for (const auto& [name, intrinsics] : cameras) {
    require(tools.count(name) == 1, "camera intrinsics '" + name + "' belong to no tool; add a tool named '" + name +
                                        "' or rename the camera");
    intrinsics.validate();
  }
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
  require(it != cameras.end(), "tool '" + name + "' has no camera intrinsics; back-projection needs a camera tool");
  return it->second;
}

namespace {

Eigen::Matrix4d to_matrix(const Affine34& P) {
  Eigen::Matrix4d M = Eigen::Matrix4d::Identity();
  M.topRows<3>() = P;
  return M;
}

}  // namespace

Eigen::Matrix4d KinematicModel::flange_pose(const double* controls) const {
  validate();
  require_controls(controls, dof(), dof());
  return to_matrix(Chain(*this, Eigen::Matrix4d::Identity()).pose(controls));
}

Eigen::Matrix4d KinematicModel::tool_pose(const std::string& name, const double* controls) const {
  validate();
  require_controls(controls, dof(), dof());
  return to_matrix(Chain(*this, tool(name)).pose(controls));
}

void KinematicModel::tool_poses(const std::string& name, const double* controls, std::size_t n, double* out) const {
  validate();
  require_controls(controls, n * dof(), dof());
  const Chain chain(*this, tool(name));
  const std::size_t J = dof();
  for (std::size_t i = 0; i < n; ++i) {
    const Affine34 P = chain.pose(controls + i * J);
    double* o = out + 16 * i;
    for (int r = 0; r < 3; ++r)
      for (int c = 0; c < 4; ++c) o[4 * r + c] = P(r, c);
    o[12] = 0.0;
    o[13] = 0.0;
    o[14] = 0.0;
    o[15] = 1.0;
  }
}

void KinematicModel::tool_points(const std::string& name, const double* controls, const double* local,
                                 std::size_t n, double* out) const {
  validate();
  require_controls(controls, n * dof(), dof());
  const Chain chain(*this, tool(name));
  const std::size_t J = dof();
  for (std::size_t i = 0; i < n; ++i) {
    const Eigen::Vector3d x(local[3 * i], local[3 * i + 1], local[3 * i + 2]);
    if (!x.allFinite()) throw std::invalid_argument("tool-frame point " + std::to_string(i) + " contains NaN or Inf");
    Eigen::Map<Eigen::Vector3d>(out + 3 * i) = chain.point(controls + i * J, x);
  }
}

void KinematicModel::edm_points(const std::string& name, const double* controls, const double* distance,
                                std::size_t n, double* out) const {
  validate();
  require_controls(controls, n * dof(), dof());
  const Chain chain(*this, tool(name));
  const std::size_t J = dof();
  for (std::size_t i = 0; i < n; ++i) {
    if (!std::isfinite(distance[i]))
      throw std::invalid_argument("distance " + std::to_string(i) + " is NaN or Inf; pass metres");
    Eigen::Map<Eigen::Vector3d>(out + 3 * i) = chain.point(controls + i * J, Eigen::Vector3d(0.0, 0.0, distance[i]));
  }
}

void KinematicModel::backproject(const std::string& name, const double* controls, const double* pixels,
                                 const double* distance, std::size_t n, double* out) const {
  validate();
  require_controls(controls, n * dof(), dof());
  const CameraIntrinsics& intrinsics = camera(name);
  const Chain chain(*this, tool(name));
  const std::size_t J = dof();
  for (std::size_t i = 0; i < n; ++i) {
    const double u = pixels[2 * i], v = pixels[2 * i + 1];
    if (!(std::isfinite(u) && std::isfinite(v) && std::isfinite(distance[i])))
      throw std::invalid_argument("pixel or ray length " + std::to_string(i) + " is NaN or Inf; pass finite pixels and metres");
    Eigen::Map<Eigen::Vector3d>(out + 3 * i) = chain.point(controls + i * J, distance[i] * intrinsics.ray(u, v));
  }
}

}  // namespace rtsceres
