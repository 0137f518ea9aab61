// The forward-kinematics model of a robotic total station (paper eq. 9-12, 74-75, 96):
// a 6-DOF base transform, a chain of revolute DH joints and named 6-DOF tool transforms.
#pragma once

#include <cstddef>
#include <map>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "rtsceres/kinematics/dh.hpp"
#include "rtsceres/kinematics/pose_kernel.hpp"
#include "rtsceres/sensors/camera.hpp"
#include "rtsceres/sensors/sensor_corrections.hpp"

namespace rtsceres {

/// M_{B,T}^{(k)}(q) = M_B M_{1,2}(q_1) ... M_{M-1,M}(q_{M-1}) M_T^{(k)} (eq. 9-10).
/// For an RTS the controls are q = (phi, theta): joint 1 is the horizontal (Hz) axis, joint 2
/// the vertical (V) axis. Tool frames have z along the EDM ray / camera principal ray; a camera
/// tool's x, y follow image u, v and its intrinsics (with lens distortion) sit in `cameras` under
/// the tool's name. Controls and EDM distances are readings: every call below turns them into
/// the true angles and distances of the geometry first (sensor_corrections.hpp), so that with
/// encoder and EDM errors F_EDM, F_CAM and the poses are those of the instrument that reported
/// the readings.
struct KinematicModel {
  Eigen::Matrix4d base = Eigen::Matrix4d::Identity();
  std::vector<DHJoint> joints;
  std::map<std::string, Eigen::Matrix4d> tools;
  std::map<std::string, CameraIntrinsics> cameras;
  /// Reading errors of the angle encoders: empty (none), or one per joint.
  std::vector<EncoderError> encoders;
  /// Reading error of the EDM (edm_points takes distance readings; aim returns them).
  EdmError edm;

  /// Number of joints, the length of a control vector.
  std::size_t dof() const { return joints.size(); }

  /// Throws std::invalid_argument unless every transform is rigid and finite, every DH value is
  /// finite, there is at least one joint, every camera belongs to a tool and the encoder (none or
  /// one per joint) and EDM errors are valid.
  void validate() const;

  /// True if some encoder error is not zero.
  bool has_encoder_errors() const;
  /// The true control angles psi of control readings q (n x dof, row-major; may alias `out`):
  /// psi_k = EncoderError::true_angle(q_k) per joint; a copy without encoder errors.
  void true_controls(const double* readings, std::size_t n, double* out) const;
  /// The readings q_k = psi_k + e_k(psi_k) of true control angles (n x dof; may alias `out`).
  void control_readings(const double* true_angles, std::size_t n, double* out) const;

  /// The tool transform M_T of `tool`; throws std::invalid_argument naming the known tools.
  const Eigen::Matrix4d& tool(const std::string& name) const;
  /// The intrinsics of camera tool `tool`; throws std::invalid_argument if it has none.
  const CameraIntrinsics& camera(const std::string& tool) const;

  /// Pose of the last link frame, M_B M_{1,2} ... M_{M-1,M} (eq. 9), at `controls` (length dof()).
  Eigen::Matrix4d flange_pose(const double* controls) const;
  /// Pose of `tool` in the reference frame at `controls` (length dof()), eq. 10.
  Eigen::Matrix4d tool_pose(const std::string& tool, const double* controls) const;

  /// Batched eq. 10 for n control vectors (`controls` is n x dof, row-major); writes n row-major
  /// 4x4 matrices to `out` (16 n doubles). The constant parts of the chain are composed once and
  /// nothing is allocated per pose; two-joint models (an RTS) run a vectorised kernel chosen for
  /// the CPU (pose_kernel.hpp), `stores` says how it writes `out`. A non-finite control throws
  /// std::invalid_argument; `out` may then be partly written. Two-joint batches of at least
  /// 2^16 poses are split over `threads` threads (<= 0: one per hardware thread), each computing
  /// a contiguous range; the poses are the same bit for bit whatever the thread count.
  void tool_poses(const std::string& tool, const double* controls, std::size_t n, double* out,
                  PoseStores stores = PoseStores::automatic, int threads = 0) const;
  /// The same for a two-joint model with the controls in one array per joint: pose i at
  /// (q1[i], q2[i]), e.g. separate phi and theta arrays, which then need no interleaving.
  void tool_poses(const std::string& tool, const double* q1, const double* q2, std::size_t n, double* out,
                  PoseStores stores = PoseStores::automatic, int threads = 0) const;

  /// Reference-frame points of tool-frame points: out_i = M_{B,T}(q_i) [local_i; 1] (eq. 11).
  /// `local` and `out` are n x 3 row-major.
  void tool_points(const std::string& tool, const double* controls, const double* local, std::size_t n,
                   double* out) const;

  /// Derivatives of those points by the controls: out_i = d(M_{B,T}(q_i) [local_i; 1]) / dq_i,
  /// 3 x dof row-major per point (n x 3 x dof in all), column k = z_k x (x_i - o_k) for the axis
  /// z_k and origin o_k of joint k at q_i (a revolute joint turns the point about its axis). With
  /// encoder errors the controls are readings and column k is divided by 1 + e_k'(psi_k).
  void point_control_jacobians(const std::string& tool, const double* controls, const double* local, std::size_t n,
                               double* out) const;

  /// F_EDM (eq. 11, 74-76): the point at distance d_i on the z axis of `tool`.
  void edm_points(const std::string& tool, const double* controls, const double* distance, std::size_t n,
                  double* out) const;

  /// F_CAM (eq. 12, 96): the point at ray length d_i from the camera centre on the view ray of
  /// pixel (u_i, v_i) of camera `tool`. `pixels` is n x 2 row-major.
  void backproject(const std::string& tool, const double* controls, const double* pixels, const double* distance,
                   std::size_t n, double* out) const;
};

}  // namespace rtsceres
