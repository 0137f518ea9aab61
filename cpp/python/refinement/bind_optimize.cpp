// Bindings of the refinement (paper Sec. 4.3): optimize_points, group_positions and OptimizeResult.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <map>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include <pybind11/functional.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include "refinement/bind_options.hpp"
#include "numpy_convert.hpp"
#include "rtsceres/refinement/optimize.hpp"

namespace py = pybind11;
using namespace pybind11::literals;
using namespace rtsceres;
using namespace rtsceres::python;

namespace {

/// A 1-D float64 array of length n (n = -1: any length), ValueError otherwise.
DoubleArray vector_arg(py::handle obj, const std::string& name, py::ssize_t n) {
  DoubleArray a = as_double_array(obj, name);
  if (a.ndim() != 1 || (n >= 0 && a.shape(0) != n))
    throw py::value_error(name + " must have shape (" + (n >= 0 ? std::to_string(n) : std::string("N")) + ",), got " +
                          shape_string(a));
  return a;
}

DoubleArray points_arg(py::handle obj, const std::string& name, py::ssize_t n) {
  DoubleArray a = as_double_array(obj, name);
  if (a.ndim() != 2 || a.shape(0) != n || a.shape(1) != 3)
    throw py::value_error(name + " must have shape (" + std::to_string(n) + ", 3), got " + shape_string(a));
  return a;
}

/// One name per point (a str repeats for every point): the tools, or the point sources. Calls
/// on_run(first, count, name) for each run of points that share one str object (per-point names
/// repeat a few objects: each run is converted and looked at once), in point order.
template <class OnRun>
void for_each_name_run(py::handle obj, py::ssize_t n, const std::string& what, const std::string& item_kind,
                       const OnRun& on_run) {
  if (py::isinstance<py::str>(obj)) return on_run(std::size_t{0}, static_cast<std::size_t>(n), obj.cast<std::string>());
  if (!py::isinstance<py::sequence>(obj) || py::isinstance<py::bytes>(obj))
    throw py::value_error(what + " must be a " + item_kind + " or a sequence of " + std::to_string(n) + " of them");
  // A list or tuple as it is, any other sequence copied into one (PySequence_Fast): its items
  // are then read without a call or a reference count each.
  const py::object fast = py::reinterpret_steal<py::object>(PySequence_Fast(obj.ptr(), "a sequence"));
  if (!fast) throw py::error_already_set();
  const auto size = static_cast<py::ssize_t>(PySequence_Fast_GET_SIZE(fast.ptr()));
  if (size != n)
    throw py::value_error(what + " must hold one " + item_kind + " per point: got " + std::to_string(size) +
                          " for " + std::to_string(n) + " points");
  PyObject** items = PySequence_Fast_ITEMS(fast.ptr());
  for (py::ssize_t i = 0; i < n;) {
    PyObject* item = items[i];
    if (!PyUnicode_Check(item))
      throw py::value_error(what + "[" + std::to_string(i) + "] must be a str, got " + Py_TYPE(item)->tp_name);
    py::ssize_t end = i + 1;
    while (end < n && items[end] == item) ++end;
    on_run(static_cast<std::size_t>(i), static_cast<std::size_t>(end - i), py::handle(item).cast<std::string>());
    i = end;
  }
}

const char* kOptimizeDoc = R"doc(
Refine `model` against measured points (paper Sec. 4.3, eq. 98-99): bounded Levenberg-Marquardt
(Ceres) over the base, DH and tool parameters, residual = model point - measured point.

Point i was measured at control readings (phi[i], theta[i]) as `measured[i]` (reference frame,
m); it is the point `local[i]` (m) of tool `tool[i]`, or, by `sources[i]`: "point" (that local
point), "edm" (the EDM point of the distance reading `distances[i]`, through the model's EDM
error), "pixel" (the point at ray length `distances[i]` on the view ray of pixel `pixels[i]` of
the tool's camera, through its K and lens distortion). The model's encoder errors turn the
readings into angles. With sensors='identified' (default) the lens distortion, encoder harmonics
and EDM scale / cyclic error that the points identify are estimated too (result.identification).
Points with equal controls form one residual block.

options: an OptimizeOptions (default: its defaults); further keyword arguments set its fields
    for this call, e.g. gauge="free", loss="huber", constant=["joint1"], callback=f (see
    OptimizeOptions for every field, its meaning and its default).

The GIL is released while Ceres runs (except inside the callback).
)doc";

/// The observations of optimize_points' arguments (see kOptimizeDoc), ValueError for bad ones.
std::vector<Observation> observations_arg(const KinematicModel& model, const std::string& caller, py::object phi,
                                          py::object theta, py::object tool, py::object local, py::object measured,
                                          py::object weights, py::object sources, py::object distances,
                                          py::object pixels) {
  if (model.dof() != 2)
    throw py::value_error(caller + " takes (phi, theta) and needs a 2-joint model; this model has " +
                          std::to_string(model.dof()) + " joints");
  const DoubleArray p = vector_arg(phi, "phi", -1);
  const py::ssize_t n = p.shape(0);
  if (n == 0) throw py::value_error("no points: phi, theta, tool, local and measured are empty");
  const DoubleArray t = vector_arg(theta, "theta", n);
  const DoubleArray x = points_arg(local, "local", n);
  const DoubleArray y = points_arg(measured, "measured", n);
  const bool weighted = !weights.is_none();
  DoubleArray w;
  if (weighted) w = vector_arg(weights, "weights", n);
  // The observations filled field by field, the names and sources run by run straight into them.
  std::vector<Observation> obs(static_cast<std::size_t>(n));
  for_each_name_run(tool, n, "tool", "tool name", [&](std::size_t first, std::size_t count, const std::string& name) {
    for (std::size_t i = first; i < first + count; ++i) obs[i].tool = name;
  });
  DoubleArray dist, pix;
  bool has_pixels = false;
  if (!sources.is_none()) {
    for_each_name_run(sources, n, "sources", "source name", [&](std::size_t first, std::size_t count,
                                                                const std::string& kind) {
      PointSource s = PointSource::kToolPoint;
      if (kind == "edm") s = PointSource::kEdmReading;
      else if (kind == "pixel") s = PointSource::kPixel, has_pixels = true;
      else if (kind != "point")
        throw py::value_error("sources[" + std::to_string(first) + "] must be 'point', 'edm' or 'pixel', got '" + kind +
                              "'");
      for (std::size_t i = first; i < first + count; ++i) obs[i].source = s;
    });
    dist = vector_arg(distances, "distances", n);
    if (!pixels.is_none()) {
      pix = as_double_array(pixels, "pixels");
      if (pix.ndim() != 2 || pix.shape(0) != n || pix.shape(1) != 2)
        throw py::value_error("pixels must have shape (" + std::to_string(n) + ", 2), got " + shape_string(pix));
    }
    if (has_pixels && pixels.is_none())
      throw py::value_error("sources has 'pixel' points: pass pixels=(n, 2) pixel coordinates");
  } else if (!distances.is_none() || !pixels.is_none()) {
    throw py::value_error("distances and pixels need sources=['point' | 'edm' | 'pixel', ...]");
  }

  for (py::ssize_t i = 0; i < n; ++i) {
    Observation& ob = obs[static_cast<std::size_t>(i)];
    ob.controls = {p.data()[i], t.data()[i]};
    ob.local = Eigen::Map<const Eigen::Vector3d>(x.data() + 3 * i);
    ob.measured = Eigen::Map<const Eigen::Vector3d>(y.data() + 3 * i);
    ob.weight = weighted ? w.data()[i] : 1.0;
    if (ob.source != PointSource::kToolPoint) ob.distance = dist.data()[i];
    if (ob.source == PointSource::kPixel) ob.pixel = Eigen::Map<const Eigen::Vector2d>(pix.data() + 2 * i);
  }
  return obs;
}


const char* kResidualJacobianDoc = R"doc(
The refinement's residuals and their Jacobian by its free parameters: the problem
optimize_points would solve for the same arguments (same weighting, gauge, `constant`, sensor
terms identified at the start, position_covariances whitening), each control position's cost
function of the Ceres refinement (rtsceres' PositionCost, paper Sec. 4.3 eq. 99 with eq. 10
applied right to left) evaluated by ceres::CostFunction::Evaluate with Jacobians: analytic, or
Ceres's automatic differentiation (Jets) with derivatives="automatic". Nothing is solved.

Returns a dict:
  residuals        (3n,) rows 3i..3i+2 of point i: sqrt(w_i) (model point - measured point)
                   (whitened within its position with position_covariances; 0 for weight 0;
                   a robust loss is not applied)
  jacobian         (3n, k) d residuals / d parameters
  parameters       (k,) the free parameters where evaluated, solver coordinates in block order:
                   Euler angles (rotations="euler") or chart coordinates about the start's
                   rotations ("manifold": 0 at the start), m, rad, the sensor terms' units
  parameter_names  k names ("base.alpha" or "base.w1", "joint1.d", "tool.cam.tx", "camera.cam.k1")
  held             what the gauge, `constant` and the identification hold

parameters: (k,) values to evaluate at instead of the start's (same order and coordinates), e.g.
    a least-squares solver's iterate; the start model still defines the problem (its charts,
    which sensor terms are free). With rotations="euler", gauge="free", sensors="none" the k = 26
    parameters are eq. 99's (base, joints, tools in name order; Euler angles ZYX).
Other arguments as for optimize_points.
)doc";

void bind_optimize_result(py::module_& m) {
  py::class_<OptimizeResult>(m, "OptimizeResult", "Result of optimize_points / rtsceres.optimize.")
      .def_property(
          "model", [](const OptimizeResult& r) { return r.model; },
          [](OptimizeResult& r, const KinematicModel& model) {
            model.validate();
            r.model = model;
          },
          "The optimised KinematicModel (a copy; assign a whole model to replace it, e.g. to alias a tool).")
      .def_readonly("initial_cost", &OptimizeResult::initial_cost, "1/2 sum of squared residuals at the start.")
      .def_readonly("final_cost", &OptimizeResult::final_cost, "1/2 sum of squared residuals at the solution.")
      .def_readonly("iterations", &OptimizeResult::iterations, "Minimizer iterations after the start.")
      .def_readonly("termination", &OptimizeResult::termination,
                    "CONVERGENCE, NO_CONVERGENCE, USER_SUCCESS, FAILURE, ...")
      .def_readonly("message", &OptimizeResult::message, "Ceres's explanation of the termination.")
      .def_readonly("time_s", &OptimizeResult::time_s, "Wall time of the whole call, s.")
      .def_readonly("solve_time_s", &OptimizeResult::solve_time_s, "Wall time of ceres::Solve, s.")
      .def_readonly("rank", &OptimizeResult::rank,
                    "Numerical rank of the Jacobian at the solution (relative tolerance RANK_TOLERANCE).")
      .def_readonly("condition", &OptimizeResult::condition,
                    "Largest / smallest singular value of the Jacobian (solver coordinates; inf if singular).")
      .def_property_readonly(
          "singular_values",
          [](const OptimizeResult& r) {
            return to_numpy(Eigen::Map<const Eigen::VectorXd>(r.singular_values.data(), r.singular_values.size()));
          },
          "Singular values of the Jacobian, decreasing.")
      .def_readonly("parameter_names", &OptimizeResult::parameter_names,
                    "Names of `parameters` (eq. 99 order): base.alpha .. base.tz, joint1.d, joint1.gamma_offset, "
                    "joint1.a, joint1.alpha, ..., tool.<name>.alpha .. tool.<name>.tz.")
      .def_property_readonly(
          "parameters", [](const OptimizeResult& r) { return to_numpy(r.parameters); },
          "The parameters of eq. 99 in table form (rotations as ZYX Euler angles, like the paper's Tables 6-7).")
      .def_property_readonly(
          "standard_deviations",
          [](const OptimizeResult& r) -> py::object {
            if (r.standard_deviations.size() == 0) return py::none();
            return to_numpy(r.standard_deviations);
          },
          "Standard deviations of `parameters` (0 for held ones), or None (gauge 'free', rank deficient, no "
          "redundancy; see `notes`).")
      .def_readonly("held", &OptimizeResult::held,
                    "What was held constant (gauge, `constant`, sensor terms the observations do not identify).")
      .def_property_readonly(
          "identification",
          [](const OptimizeResult& r) {
            py::list out;
            for (const ParameterIdentification& e : r.identification)
              out.append(py::dict("name"_a = e.name, "estimated"_a = e.estimated, "independence"_a = e.independence,
                                  "reason"_a = e.reason));
            return out;
          },
          "One dict per candidate sensor parameter (name, estimated, independence, reason): whether the "
          "observations identify it (independence = sine of the angle of its Jacobian column to the span of the "
          "others, at the start; >= IDENTIFICATION_TOLERANCE to be estimated). Its standard deviation is in "
          "standard_deviations under the same name.")
      .def_readonly("notes", &OptimizeResult::notes, "Remarks, e.g. why there are no standard deviations.")
      .def_readonly("num_residuals", &OptimizeResult::num_residuals, "3 per point.")
      .def_readonly("num_parameters", &OptimizeResult::num_parameters, "Free parameters seen by the solver.")
      .def_readonly("num_positions", &OptimizeResult::num_positions, "Distinct control positions.")
      .def_readonly("num_points", &OptimizeResult::num_points, "Points with weight > 0.")
      .def_readonly("variance_factor", &OptimizeResult::variance_factor,
                    "2 final_cost / (num_residuals - num_parameters): the estimated variance of a residual; ~1 when "
                    "position_covariances describe the noise (less where directions without noise are floored).")
      .def("__repr__", [](const OptimizeResult& r) {
        char buf[256];
        std::snprintf(buf, sizeof buf,
                      "<OptimizeResult %s: %d iterations, cost %.3e -> %.3e, rank %d of %d, condition %.3g, %.3g ms>",
                      r.termination.c_str(), r.iterations, r.initial_cost, r.final_cost, r.rank, r.num_parameters,
                      r.condition, 1e3 * r.time_s);
        return std::string(buf);
      });
}

void bind_optimize_points(py::module_& m) {
  m.def(
      "optimize_points",
      // `model` by value: copied with the GIL held, as the solve runs without it while other Python
      // threads may reassign the same model's tools (see kinematics/bind_model.cpp).
      [](KinematicModel model, py::object phi, py::object theta, py::object tool, py::object local,
         py::object measured, py::object weights, py::object sources, py::object distances, py::object pixels,
         std::optional<OptimizeOptions> options, const py::kwargs& fields) {
        std::vector<Observation> obs = observations_arg(model, "optimize_points", phi, theta, tool, local, measured,
                                                        weights, sources, distances, pixels);
        const OptimizeOptions o = with_fields(options ? *options : OptimizeOptions{}, fields);
        OptimizeResult result;
        {
          py::gil_scoped_release release;
          result = optimize(model, std::move(obs), o);  // resolved in place: nothing reads them after
        }
        // The options (holding the callback, a Python reference) are released here, with the GIL held.
        return result;
      },
      kOptimizeDoc, "model"_a, "phi"_a, "theta"_a, "tool"_a, "local"_a, "measured"_a, "weights"_a = py::none(),
      py::kw_only(), "sources"_a = py::none(), "distances"_a = py::none(), "pixels"_a = py::none(),
      "options"_a = py::none());
}


void bind_residual_jacobian(py::module_& m) {
  m.def(
      "refinement_residuals",
      [](const KinematicModel& model, py::object phi, py::object theta, py::object tool, py::object local,
         py::object measured, py::object weights, py::object sources, py::object distances, py::object pixels,
         py::object parameters, std::optional<OptimizeOptions> options, const py::kwargs& fields) {
        const std::vector<Observation> obs = observations_arg(model, "refinement_residuals", phi, theta, tool, local,
                                                              measured, weights, sources, distances, pixels);
        const OptimizeOptions o = with_fields(options ? *options : OptimizeOptions{}, fields);
        std::optional<Eigen::VectorXd> at;
        if (!parameters.is_none()) {
          const DoubleArray a = vector_arg(parameters, "parameters", -1);
          at = Eigen::Map<const Eigen::VectorXd>(a.data(), a.shape(0));
        }
        ResidualJacobian rj;
        {
          // Small problems are evaluated many times by a solver; the copy of the model keeps this
          // thread-safe without the GIL.
          const KinematicModel copy = model;
          py::gil_scoped_release release;
          rj = residual_jacobian(copy, obs, o, at ? &*at : nullptr);
        }
        // Always (3n, k), also for k = 1 (to_numpy makes one column a vector).
        py::array_t<double> jacobian({static_cast<py::ssize_t>(rj.jacobian.rows()), static_cast<py::ssize_t>(rj.jacobian.cols())});
        Eigen::Map<Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>>(
            jacobian.mutable_data(), rj.jacobian.rows(), rj.jacobian.cols()) = rj.jacobian;
        return py::dict("residuals"_a = to_numpy(rj.residuals), "jacobian"_a = jacobian,
                        "parameters"_a = to_numpy(rj.parameters), "parameter_names"_a = rj.parameter_names,
                        "held"_a = rj.held);
      },
      kResidualJacobianDoc, "model"_a, "phi"_a, "theta"_a, "tool"_a, "local"_a, "measured"_a, "weights"_a = py::none(),
      py::kw_only(), "sources"_a = py::none(), "distances"_a = py::none(), "pixels"_a = py::none(),
      "parameters"_a = py::none(), "options"_a = py::none());
}

}  // namespace

void bind_optimize(py::module_& m) {
  m.attr("RANK_TOLERANCE") = kRankTolerance;
  m.attr("COLLINEAR_TOLERANCE") = kCollinearTolerance;
  m.attr("IDENTIFICATION_TOLERANCE") = kIdentificationTolerance;
  bind_optimize_options(m);
  bind_optimize_result(m);
  bind_optimize_points(m);
  bind_residual_jacobian(m);
  m.def(
      "group_positions",
      [](py::object phi, py::object theta, py::object weights) {
        const DoubleArray p = vector_arg(phi, "phi", -1);
        const py::ssize_t n = p.shape(0);
        const DoubleArray t = vector_arg(theta, "theta", n);
        require_finite_array(p, "phi");
        require_finite_array(t, "theta");
        std::vector<double> w(static_cast<std::size_t>(n), 1.0);
        if (!weights.is_none()) {
          const DoubleArray wa = vector_arg(weights, "weights", n);
          w.assign(wa.data(), wa.data() + n);
        }
        std::vector<Observation> obs(static_cast<std::size_t>(n));
        for (py::ssize_t i = 0; i < n; ++i) obs[static_cast<std::size_t>(i)].controls = {p.data()[i], t.data()[i]};
        py::list out;
        for (const std::vector<std::size_t>& members : group_positions(obs, w)) {
          py::array_t<py::ssize_t> a(static_cast<py::ssize_t>(members.size()));
          for (std::size_t j = 0; j < members.size(); ++j) a.mutable_data()[j] = static_cast<py::ssize_t>(members[j]);
          out.append(a);
        }
        return out;
      },
      "phi"_a, "theta"_a, "weights"_a = py::none(),
      "The control positions of points at (phi[i], theta[i]): for each distinct (phi, theta), the indices of its "
      "points of positive weight (int arrays), positions in order of first appearance. optimize_points forms one "
      "residual block per position in this order, the order of its position_covariances.");
}
