#include "refinement/gauge.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <sstream>
#include <stdexcept>
#include <string>

#include <Eigen/Eigenvalues>
#include <Eigen/Geometry>

#include "linear_algebra/jacobi_svd.hpp"
#include "refinement/optimize_options.hpp"
#include "rtsceres/kinematics/transforms.hpp"

namespace rtsceres::refinement {
namespace {

/// An orthonormal, right-handed basis whose third column is the unit vector `axis`.
Mat3 basis_with_third_axis(const Vec3& axis) {
  const Vec3 z = axis.normalized();
  const Vec3 helper = std::abs(z.x()) < 0.9 ? Vec3::UnitX() : Vec3::UnitY();
  const Vec3 x = helper.cross(z).normalized();
  Mat3 B;
  B.col(0) = x;
  B.col(1) = z.cross(x);
  B.col(2) = z;
  return B;
}

/// How the observed tool-frame points of one tool constrain its rotation.
struct ToolSpread {
  enum { kFull, kCollinear, kSinglePoint } kind = kFull;
  Vec3 axis = Vec3::UnitZ();  // direction of the line (kCollinear)
};

ToolSpread tool_spread(const std::vector<Vec3>& points) {
  Vec3 mean = Vec3::Zero();
  double scale = 0.0;
  for (const Vec3& p : points) {
    mean += p;
    scale = std::max(scale, p.norm());
  }
  mean /= static_cast<double>(points.size());
  Mat3 scatter = Mat3::Zero();
  for (const Vec3& p : points) scatter += (p - mean) * (p - mean).transpose();
  scatter /= static_cast<double>(points.size());
  const Eigen::SelfAdjointEigenSolver<Mat3> eig(scatter);
  const Vec3 spread = eig.eigenvalues().cwiseMax(0.0).cwiseSqrt();  // increasing
  const double tol = kCollinearTolerance * std::max(scale, std::numeric_limits<double>::min());
  ToolSpread s;
  if (spread(2) <= tol) {
    s.kind = ToolSpread::kSinglePoint;
  } else if (spread(1) <= tol) {
    s.kind = ToolSpread::kCollinear;
    s.axis = eig.eigenvectors().col(2);
  }
  return s;
}

/// With the Euler parametrisation, hold the angle whose two companions best span the observable
/// rotations (those perpendicular to `axis`): the largest smallest singular value of their
/// projected axes. Next to the gimbal lock all three choices are poor (two axes nearly
/// coincide); that is the parametrisation's defect, which rotations='manifold' does not have.
int euler_angle_to_hold(const Block& rotation, const Vec3& axis) {
  const Vec3 e(rotation.values[0], rotation.values[1], rotation.values[2]);
  const Vec3 line = euler_zyx_to_rotation(e(0), e(1), e(2)) * axis;
  const Mat3 A = (Mat3::Identity() - line * line.transpose()) * euler_generator(e);
  int c = 0;
  double best = -1.0;
  for (int i = 0; i < 3; ++i) {
    Eigen::Matrix3Xd rest(3, 2);   // the library's one 3 x N SVD (linear_algebra/jacobi_svd.hpp)
    rest << A.col((i + 1) % 3), A.col((i + 2) % 3);
    const double quality = Eigen::JacobiSVD<Eigen::Matrix3Xd>(rest).singularValues()(1);
    if (quality > best) {
      best = quality;
      c = i;
    }
  }
  return c;
}

/// Holds what a tool's observed points leave unobservable in its rotation (see Gauge::kFixed).
void hold_unobserved_tool_rotation(Block& rot, const ToolSpread& spread, Rotations mode,
                                   std::vector<std::string>& held) {
  if (spread.kind == ToolSpread::kSinglePoint) {
    rot.hold();
    held.push_back(rot.name + " (gauge: one tool point observed; its rotation trades off against the translation)");
    return;
  }
  if (spread.kind != ToolSpread::kCollinear) return;
  std::ostringstream axis;
  axis.precision(6);
  axis << "(" << spread.axis.x() << ", " << spread.axis.y() << ", " << spread.axis.z() << ")";
  if (mode == Rotations::kManifold) {
    // A 2-dimensional chart: no subset manifold (which would cost a dynamic-size product per
    // residual block and evaluation).
    rot.chart.basis = basis_with_third_axis(spread.axis);
    rot.chart.dim = rot.size = 2;
    held.push_back(rot.name + " about its local axis " + axis.str() + " (gauge: the observed tool points are collinear)");
  } else {
    const int c = euler_angle_to_hold(rot, spread.axis);
    rot.held[c] = true;
    held.push_back(component_name(rot, c) + " (gauge: the observed tool points are collinear along " + axis.str() +
                   ", the rotation about that line is unobservable)");
  }
}

}  // namespace

std::vector<std::string> fix_gauge(ParameterBlocks& pb, const std::vector<Observation>& observations,
                                   const WeightedObservations& weighted, Rotations mode) {
  std::vector<std::string> held;
  const std::size_t J = pb.num_joints;
  pb.z_screw(0).hold();
  held.push_back("joint1.d, joint1.gamma_offset (gauge: the base translation along and rotation about z_1 "
                 "duplicate them)");
  pb.z_screw(J - 1).hold();
  pb.x_screw(J - 1).hold();
  held.push_back(pb.z_screw(J - 1).prefix +
                 " (gauge: Tz(d) Rz(gamma_offset) commute with the joint rotation and Tx(a) Rx(alpha) are absorbed "
                 "by the tools)");
  for (int t = 0; t < static_cast<int>(weighted.tools.size()); ++t) {
    std::vector<Vec3> points;
    for (std::size_t i = 0; i < observations.size(); ++i)
      if (weighted.weight[i] > 0.0 && observations[i].tool == weighted.tools[t]) points.push_back(observations[i].local);
    hold_unobserved_tool_rotation(pb.tool_rotation(t), tool_spread(points), mode, held);
  }
  return held;
}

void hold_constants(ParameterBlocks& pb, const OptimizeOptions& options, const std::vector<std::string>& tools,
                    std::vector<std::string>& held) {
  for (const std::string& name : options.constant) {
    // The sensor families hold every block of their kind; with no such block (sensors='none',
    // no pixels, no EDM readings) there is nothing to hold, which is not an error.
    const bool family = name == "encoders" || name == "distortion" || name == "edm";
    bool found = family;
    for (Block& b : pb.blocks) {
      const bool in_family = (name == "encoders" && b.kind == Kind::kHarmonic) ||
                             (name == "distortion" && (b.kind == Kind::kRadial || b.kind == Kind::kTangential));
      if (in_family || name == b.prefix || name == b.name) {
        b.hold();
        found = true;
        continue;
      }
      for (int i = 0; i < b.reported_size(); ++i) {
        if (name != component_name(b, i)) continue;
        if (b.kind == Kind::kRotation && options.rotations == Rotations::kManifold)
          throw std::invalid_argument("'" + name + "' is an Euler angle; with rotations='manifold' hold the whole "
                                      "rotation ('" + b.name + "') or use rotations='euler'");
        b.held[i] = true;
        found = true;
      }
    }
    if (!found) {
      std::string known = "base, base.rotation, base.translation, base.tx, joint1, joint1.d, joint1.alpha";
      for (const std::string& t : tools) known += ", tool." + t + ", tool." + t + ".rotation, tool." + t + ".tz";
      known += ", and for the sensor terms encoders, encoder.joint1, encoder.joint1.h1, encoder.joint1.h1.cos, edm, "
               "edm.scale, edm.cyclic, distortion";
      for (const Block& b : pb.blocks)
        if (b.kind == Kind::kRadial) known += ", " + b.prefix + ", " + b.prefix + ".k1";
      throw std::invalid_argument("constant: unknown parameter or group '" + name +
                                  "'; use names like " + known + " (tools must have observations)");
    }
    held.push_back(name + " (constant)");
  }
}

void require_start_inside_bounds(const ParameterBlocks& pb) {
  for (const Block& b : pb.blocks)
    for (int i = 0; i < b.size; ++i) {
      if (b.held[i] || !(std::abs(b.values[i]) > b.bound[i])) continue;
      const ComponentUnit u = component_unit(b, i);
      const std::string unit = *u.unit ? std::string(" ") + u.unit : std::string();
      throw std::invalid_argument("start model: " + component_name(b, i) + " = " + fmt(b.values[i]) + unit +
                                  " is outside the bound [" + fmt(-b.bound[i]) + ", " + fmt(b.bound[i]) + "]" + unit +
                                  "; start inside the bounds or widen " + u.bound_option);
    }
}

}  // namespace rtsceres::refinement
