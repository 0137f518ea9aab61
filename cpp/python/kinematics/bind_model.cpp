// Python bindings of KinematicModel (eq. 9-12): its parts, readings, batched poses and points,
// and the choice of the pose kernel's instruction-set variant.
#include <algorithm>
#include <cmath>
#include <map>
#include <string>
#include <vector>

#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include "numpy_convert.hpp"
#include "rtsceres/errors.hpp"
#include "rtsceres/kinematics/kinematic_model.hpp"
#include "rtsceres/kinematics/pose_kernel.hpp"
#include "rtsceres/kinematics/spherical_model.hpp"
#include "rtsceres/kinematics/transforms.hpp"

namespace py = pybind11;
using namespace pybind11::literals;
using rtsceres::CameraIntrinsics;
using rtsceres::DHJoint;
using rtsceres::EdmError;
using rtsceres::EncoderError;
using rtsceres::KinematicModel;
using rtsceres::PoseStores;
using namespace rtsceres::python;

namespace {

std::map<std::string, Eigen::Matrix4d> to_tools(const py::dict& tools) {
  std::map<std::string, Eigen::Matrix4d> out;
  for (const auto& [key, value] : tools) {
    const std::string name = py::str(key);
    out[name] = to_fixed<4, 4>(value, "tool '" + name + "'");
  }
  return out;
}

py::dict from_tools(const std::map<std::string, Eigen::Matrix4d>& tools) {
  py::dict out;
  for (const auto& [name, T] : tools) out[py::str(name)] = to_numpy(T);
  return out;
}

// Thread safety: other Python threads may reassign a model's base, joints, tools or cameras while
// one of its methods computes. A batch of at least kGilFreeBatch elements therefore computes on a
// copy of the model made while the GIL is held, and releases the GIL; a smaller one, where the
// copy would cost more than the batch (a few microseconds against tens of nanoseconds a pose),
// computes on the model itself with the GIL held, so that no other Python thread runs meanwhile.
constexpr std::size_t kGilFreeBatch = 1024;

template <class Compute>
void compute_on_model(const KinematicModel& k, std::size_t n, Compute&& compute) {
  if (n < kGilFreeBatch) {
    compute(k);
    return;
  }
  const KinematicModel snapshot = k;
  py::gil_scoped_release release;
  compute(snapshot);
}

void require_rts(const KinematicModel& model) {
  if (model.dof() != 2)
    throw py::value_error("this call takes (phi, theta) and needs a 2-joint model; this model has " +
                          std::to_string(model.dof()) + " joints");
}

/// Interleaves broadcast phi, theta into the n x 2 control layout of the C++ API.
/// Filled by push_back after one reserve: q(2 n) would first write zeros to every element.
std::vector<double> interleave(const BroadcastOperand& phi, const BroadcastOperand& theta, std::size_t n) {
  std::vector<double> q;
  q.reserve(2 * n);
  const double *p = phi.data(), *t = theta.data();
  for (std::size_t i = 0; i < n; ++i) {
    q.push_back(p[i]);
    q.push_back(t[i]);
  }
  return q;
}

/// The array tool_pose writes poses of the broadcast shape `shape` to: a new one if `out_arg` is
/// None, else `out_arg` itself once it is checked to be a writeable C-contiguous float64 array of
/// shape (*shape, 4, 4). Nothing is allocated on the way unless the check fails.
py::array_t<double> pose_output(const py::object& out_arg, const std::vector<py::ssize_t>& shape) {
  if (out_arg.is_none()) return empty_array(shape, {4, 4});
  // A caller's buffer: repeated batches then skip allocating (and first touching) the 128 bytes
  // per pose that dominate the call (benchmarks/bench_fk.py).
  if (!py::isinstance<py::array_t<double>>(out_arg)) throw py::value_error("out must be a float64 numpy array");
  auto out = py::reinterpret_borrow<py::array_t<double>>(out_arg);
  const auto nd = static_cast<py::ssize_t>(shape.size());
  bool same_shape = out.ndim() == nd + 2 && out.shape(nd) == 4 && out.shape(nd + 1) == 4;
  for (py::ssize_t d = 0; same_shape && d < nd; ++d) same_shape = out.shape(d) == shape[static_cast<std::size_t>(d)];
  if (!same_shape || !(out.flags() & py::array::c_style) || !out.writeable())
    throw py::value_error("out must be a writeable, C-contiguous float64 array of shape " +
                          shape_string(empty_array(shape, {4, 4})) + ", got " + shape_string(out));
  return out;
}

/// (phi, theta) and tool-frame points local (..., 3) broadcast together, as the C++ API takes them.
struct PointArgs {
  std::vector<py::ssize_t> shape;
  std::size_t size = 0;
  std::vector<double> controls;  // n x 2
  std::vector<double> local;     // n x 3
};

PointArgs point_args(py::object phi, py::object theta, py::object local) {
  DoubleArray p = as_double_array(local, "local");
  if (p.ndim() < 1 || p.shape(p.ndim() - 1) != 3)
    throw py::value_error("local must have shape (..., 3), got " + shape_string(p));
  py::object x = p[py::make_tuple(py::ellipsis(), 0)], y = p[py::make_tuple(py::ellipsis(), 1)],
             z = p[py::make_tuple(py::ellipsis(), 2)];
  Broadcast b = broadcast({{"phi", phi}, {"theta", theta}, {"local[..., 0]", x}, {"local[..., 1]", y},
                           {"local[..., 2]", z}});
  PointArgs a{b.shape, b.size, interleave(b.arrays[0], b.arrays[1], b.size), std::vector<double>(3 * b.size)};
  for (std::size_t i = 0; i < b.size; ++i)
    for (int c = 0; c < 3; ++c) a.local[3 * i + c] = b.arrays[2 + c].data()[i];
  return a;
}

/// Construction and the parts of the model.
void bind_model_structure(py::class_<KinematicModel>& cls) {
  cls
      .def(py::init([](py::object base, std::vector<DHJoint> joints, py::dict tools,
                       std::map<std::string, CameraIntrinsics> cameras, std::vector<EncoderError> encoders,
                       const EdmError& edm) {
             KinematicModel model;
             model.base = to_fixed<4, 4>(base, "base");
             model.joints = std::move(joints);
             model.tools = to_tools(tools);
             model.cameras = std::move(cameras);
             model.encoders = std::move(encoders);
             model.edm = edm;
             model.validate();
             return model;
           }),
           "base"_a, "joints"_a, "tools"_a, "cameras"_a = std::map<std::string, CameraIntrinsics>{},
           "encoders"_a = std::vector<EncoderError>{}, "edm"_a = EdmError{},
           "encoders: the reading errors of the angle encoders, none or one per joint; edm: the error of EDM distance "
           "readings (rtsceres.EncoderError, rtsceres.EdmError; reading = true + error(true)).")
      .def_property(
          "base", [](const KinematicModel& k) { return to_numpy(k.base); },
          [](KinematicModel& k, py::object T) {
            const Eigen::Matrix4d M = to_fixed<4, 4>(T, "base");
            rtsceres::require_rigid(M, "base");
            k.base = M;
          },
          "Base transform M_B (4x4), the pose of frame 1 in the reference frame.")
      .def_property(
          "joints", [](const KinematicModel& k) { return k.joints; },
          [](KinematicModel& k, std::vector<DHJoint> joints) {
            KinematicModel trial = k;
            trial.joints = std::move(joints);
            trial.validate();
            k = std::move(trial);
          },
          "The DH joints (a copy: assign a whole list to change them).")
      .def_property(
          "tools", [](const KinematicModel& k) { return from_tools(k.tools); },
          [](KinematicModel& k, py::dict tools) {
            KinematicModel trial = k;
            trial.tools = to_tools(tools);
            trial.validate();
            k = std::move(trial);
          },
          "Tool transforms M_T by name (a copy: assign a whole dict, or use set_tool).")
      .def_property(
          "cameras", [](const KinematicModel& k) { return k.cameras; },
          [](KinematicModel& k, std::map<std::string, CameraIntrinsics> cameras) {
            KinematicModel trial = k;
            trial.cameras = std::move(cameras);
            trial.validate();
            k = std::move(trial);
          },
          "Camera intrinsics by tool name (a copy).")
      .def_property(
          "encoders", [](const KinematicModel& k) { return k.encoders; },
          [](KinematicModel& k, std::vector<EncoderError> encoders) {
            KinematicModel trial = k;
            trial.encoders = std::move(encoders);
            trial.validate();
            k = std::move(trial);
          },
          "Encoder reading errors, none or one per joint (a copy: assign a whole list).")
      .def_property(
          "edm", [](const KinematicModel& k) { return k.edm; },
          [](KinematicModel& k, const EdmError& edm) {
            KinematicModel trial = k;
            trial.edm = edm;
            trial.validate();
            k = std::move(trial);
          },
          "The error of EDM distance readings (a copy).");
}

/// Control readings and true control angles (the encoder errors).
void bind_model_readings(py::class_<KinematicModel>& cls) {
  cls
      .def(
          "true_controls",
          [](const KinematicModel& k, py::object phi, py::object theta) {
            require_rts(k);
            k.validate();
            Broadcast b = broadcast({{"phi", phi}, {"theta", theta}});
            std::vector<double> q = interleave(b.arrays[0], b.arrays[1], b.size);
            for (double x : q)
              if (!std::isfinite(x)) throw py::value_error("control readings must be finite (rad)");
            k.true_controls(q.data(), b.size, q.data());
            py::array_t<double> p(b.shape), t(b.shape);
            for (std::size_t i = 0; i < b.size; ++i) {
              p.mutable_data()[i] = q[2 * i];
              t.mutable_data()[i] = q[2 * i + 1];
            }
            return py::make_tuple(p, t);
          },
          "phi"_a, "theta"_a,
          "The true control angles (psi_phi, psi_theta) of control readings (phi, theta): reading = psi + e(psi) "
          "inverted per encoder; the readings themselves without encoder errors.")
      .def(
          "control_readings",
          [](const KinematicModel& k, py::object phi, py::object theta) {
            require_rts(k);
            k.validate();
            Broadcast b = broadcast({{"phi", phi}, {"theta", theta}});
            std::vector<double> q = interleave(b.arrays[0], b.arrays[1], b.size);
            k.control_readings(q.data(), b.size, q.data());
            py::array_t<double> p(b.shape), t(b.shape);
            for (std::size_t i = 0; i < b.size; ++i) {
              p.mutable_data()[i] = q[2 * i];
              t.mutable_data()[i] = q[2 * i + 1];
            }
            return py::make_tuple(p, t);
          },
          "phi"_a, "theta"_a, "The control readings psi + e(psi) of true control angles (the inverse of true_controls).");
}

/// Tools, the spherical model (eq. 84-88), copies.
void bind_model_tools(py::class_<KinematicModel>& cls) {
  cls
      .def(
          "set_tool",
          [](KinematicModel& k, const std::string& name, py::object T) {
            const Eigen::Matrix4d M = to_fixed<4, 4>(T, "tool '" + name + "'");
            rtsceres::require(!name.empty(), "tool names must not be empty");
            rtsceres::require_rigid(M, "tool '" + name + "'");
            k.tools[name] = M;
          },
          "name"_a, "T"_a, "Add or replace the tool transform `name`.")
      .def_static(
          "spherical",
          [](const CameraIntrinsics& camera) { return rtsceres::spherical_model(camera); },
          "camera"_a = CameraIntrinsics{2600.0, 2600.0, 0.0, 639.5, 479.5, 1280, 960},
          "The simplified model of eq. 84-88, M_BT = Rz(-phi) Rx(-theta) (eq. 91), tools 'edm' and 'cam'.")
      .def_property_readonly("dof", &KinematicModel::dof, "Number of joints.")
      .def("copy", [](const KinematicModel& k) { return KinematicModel(k); })
      .def("__copy__", [](const KinematicModel& k) { return KinematicModel(k); })
      .def("__deepcopy__", [](const KinematicModel& k, py::dict) { return KinematicModel(k); }, "memo"_a);
}

/// Batched poses of tools and of the last DH frame (eq. 9-10), broadcasting like numpy.
void bind_model_poses(py::class_<KinematicModel>& cls) {
  cls
      .def(
          "tool_pose",
          [](const KinematicModel& k, const std::string& tool, py::object phi, py::object theta, py::object out_arg,
             int threads) {
            require_rts(k);
            double q1, q2;
            if (scalar_double(phi, q1) && scalar_double(theta, q2)) {
              // One pose from two floats: no conversion to arrays, no broadcast, no copy of the
              // model (the GIL stays held); the same kernel as a batch, so the same bits.
              static const std::vector<py::ssize_t> kOnePose;  // the broadcast shape of two scalars: ()
              py::array_t<double> out = out_arg.is_none() ? new_double_array({4, 4}) : pose_output(out_arg, kOnePose);
              k.tool_poses(tool, &q1, &q2, 1, out.mutable_data(), PoseStores::cached, 1);
              return out;
            }
            // The kernel checks the controls as it reads them (a non-finite one throws).
            Broadcast b = broadcast({{"phi", phi}, {"theta", theta}}, false);
            py::array_t<double> out = pose_output(out_arg, b.shape);
            // A fresh array's pages are zeroed by the OS on first touch and then sit in cache:
            // ordinary stores there beat streaming ones, which pay off for a reused buffer.
            const PoseStores stores = out_arg.is_none() ? PoseStores::cached : PoseStores::automatic;
            double* o = out.mutable_data();
            const double* p1 = b.arrays[0].data();
            const double* p2 = b.arrays[1].data();
            compute_on_model(k, b.size,
                             [&](const KinematicModel& m) { m.tool_poses(tool, p1, p2, b.size, o, stores, threads); });
            return out;
          },
          "tool"_a, "phi"_a, "theta"_a, "out"_a = py::none(), "threads"_a = 0,
          "Pose(s) of `tool` in the reference frame (eq. 10), shape (..., 4, 4) for phi, theta broadcast together; "
          "`out` (optional) is a float64 array of that shape to write them to. Batches of at least 65,536 poses are "
          "split over `threads` threads (<= 0: one per hardware thread); the poses are the same bit for bit whatever "
          "the thread count. The GIL is released for batches of 1,024 poses and more.")
      .def(
          "flange_pose",
          [](const KinematicModel& k, py::object phi, py::object theta) {
            require_rts(k);
            Broadcast b = broadcast({{"phi", phi}, {"theta", theta}});
            const std::vector<double> q = interleave(b.arrays[0], b.arrays[1], b.size);
            py::array_t<double> out = empty_array(b.shape, {4, 4});
            double* o = out.mutable_data();
            compute_on_model(k, b.size, [&](const KinematicModel& m) {
              for (std::size_t i = 0; i < b.size; ++i)
                Eigen::Map<Eigen::Matrix<double, 4, 4, Eigen::RowMajor>>(o + 16 * i) = m.flange_pose(q.data() + 2 * i);
            });
            return out;
          },
          "phi"_a, "theta"_a,
          "Pose(s) of the last DH frame, M_B M_12(phi) M_23(theta) (eq. 9, the chain without a tool), shape "
          "(..., 4, 4) for phi, theta broadcast together.");
}

/// Batched points of tool frames (eq. 11-12) and their derivatives, broadcasting like numpy.
void bind_model_points(py::class_<KinematicModel>& cls) {
  cls
      .def(
          "tool_point",
          [](const KinematicModel& k, const std::string& tool, py::object phi, py::object theta, py::object local) {
            require_rts(k);
            const PointArgs a = point_args(phi, theta, local);
            py::array_t<double> out = empty_array(a.shape, {3});
            double* o = out.mutable_data();
            compute_on_model(k, a.size, [&](const KinematicModel& m) {
              m.tool_points(tool, a.controls.data(), a.local.data(), a.size, o);
            });
            return out;
          },
          "tool"_a, "phi"_a, "theta"_a, "local"_a,
          "Reference-frame points of tool-frame points `local` (..., 3) at (phi, theta) (eq. 11).")
      .def(
          "point_control_jacobian",
          [](const KinematicModel& k, const std::string& tool, py::object phi, py::object theta, py::object local) {
            require_rts(k);
            const PointArgs a = point_args(phi, theta, local);
            py::array_t<double> out = empty_array(a.shape, {3, 2});
            double* o = out.mutable_data();
            compute_on_model(k, a.size, [&](const KinematicModel& m) {
              m.point_control_jacobians(tool, a.controls.data(), a.local.data(), a.size, o);
            });
            return out;
          },
          "tool"_a, "phi"_a, "theta"_a, "local"_a,
          "d x / d(phi, theta) of the reference-frame points x of tool-frame points `local` (..., 3), shape "
          "(..., 3, 2): column k is z_k x (x - o_k) for the axis z_k and origin o_k of joint k.")
      .def(
          "edm_point",
          [](const KinematicModel& k, py::object phi, py::object theta, py::object d, const std::string& tool) {
            require_rts(k);
            double one[3];  // phi, theta, d
            if (scalar_double(phi, one[0]) && scalar_double(theta, one[1]) && scalar_double(d, one[2])) {
              // One point from three floats: no arrays, no broadcast; the checks and messages of
              // broadcast() below, in its order.
              const char* names[3] = {"phi", "theta", "d"};
              for (int i = 0; i < 3; ++i)
                if (!std::isfinite(one[i]))
                  throw py::value_error(std::string(names[i]) + " contains NaN or Inf; pass finite values");
              py::array_t<double> out = new_double_array({3});
              k.edm_points(tool, one, one + 2, 1, out.mutable_data());
              return out;
            }
            Broadcast b = broadcast({{"phi", phi}, {"theta", theta}, {"d", d}});
            const std::vector<double> q = interleave(b.arrays[0], b.arrays[1], b.size);
            py::array_t<double> out = empty_array(b.shape, {3});
            double* o = out.mutable_data();
            const double* dist = b.arrays[2].data();
            compute_on_model(k, b.size, [&](const KinematicModel& m) { m.edm_points(tool, q.data(), dist, b.size, o); });
            return out;
          },
          "phi"_a, "theta"_a, "d"_a, "tool"_a = "edm",
          "F_EDM (eq. 11, 74): the point at distance reading d (m) on the EDM ray, shape (..., 3); the model's EDM "
          "error is removed from d and its encoder errors from (phi, theta) first.")
      .def(
          "backproject",
          [](const KinematicModel& k, py::object phi, py::object theta, py::object u, py::object v, py::object d,
             const std::string& tool) {
            require_rts(k);
            Broadcast b = broadcast({{"phi", phi}, {"theta", theta}, {"u", u}, {"v", v}, {"d", d}});
            const std::vector<double> q = interleave(b.arrays[0], b.arrays[1], b.size);
            const std::vector<double> uv = interleave(b.arrays[2], b.arrays[3], b.size);
            py::array_t<double> out = empty_array(b.shape, {3});
            double* o = out.mutable_data();
            const double* dist = b.arrays[4].data();
            compute_on_model(k, b.size, [&](const KinematicModel& m) {
              m.backproject(tool, q.data(), uv.data(), dist, b.size, o);
            });
            return out;
          },
          "phi"_a, "theta"_a, "u"_a, "v"_a, "d"_a, "tool"_a = "cam",
          "F_CAM (eq. 12, 96): the point at ray length d (m) from the camera centre on the view ray of pixel (u, v) "
          "(lens distortion removed), shape (..., 3).")
      .def("__repr__", [](const KinematicModel& k) {
        std::string tools;
        for (const auto& entry : k.tools) tools += (tools.empty() ? "" : ", ") + entry.first;
        return "<KinematicModel: " + std::to_string(k.dof()) + " joints, tools: " + tools + ">";
      });
}

}  // namespace

void bind_model(py::module_& m) {
  py::class_<KinematicModel> model(m, "KinematicModel",
                             "Base (6 DOF) + revolute DH joints + named tools (6 DOF each) + camera intrinsics: "
                             "M_BT(phi, theta) = M_B M_12(phi) M_23(theta) M_T (eq. 9-10).");
  bind_model_structure(model);
  bind_model_readings(model);
  bind_model_tools(model);
  bind_model_poses(model);
  bind_model_points(model);

  m.def("available_pose_kernels", &rtsceres::available_pose_kernels,
        "Instruction-set variants of the batched tool_pose kernel this build has and this CPU runs, worst to best "
        "(from 'generic', 'avx2', 'avx512').");
  m.def("pose_kernel", &rtsceres::pose_kernel, "The variant tool_pose uses now (the best available by default).");
  m.def("set_pose_kernel", &rtsceres::set_pose_kernel, "name"_a,
        "Selects the tool_pose kernel variant by name, or 'auto' for the best available; process-wide. For "
        "comparisons and benchmarks: every variant computes the same poses to round-off.");
}
