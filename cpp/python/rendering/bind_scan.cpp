// RayScene.scan_edm: the EDM rays of a grid of pointings cast in C++ (rendering/edm_scan.hpp).
#include <cstdint>
#include <string>

#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>

#include "numpy_convert.hpp"
#include "rtsceres/rendering/edm_scan.hpp"

namespace py = pybind11;
using namespace pybind11::literals;
using rtsceres::python::as_double_array;
using rtsceres::python::shape_string;

namespace {

/// A clear error unless the angle array `a` named `name` is a 2-D grid.
void require_grid(const rtsceres::python::DoubleArray& a, const std::string& name) {
  if (a.ndim() != 2) throw py::value_error(name + " must be a 2-D grid of angles (rows, cols), got " + shape_string(a));
}

py::tuple scan_edm(const rtsceres::SceneGeometry& scene, const rtsceres::KinematicModel& model,
                   const std::string& tool, py::object phi, py::object theta, py::object reflectivity,
                   bool packets_along_rows, int threads) {
  const rtsceres::python::DoubleArray p = as_double_array(phi, "phi"), t = as_double_array(theta, "theta");
  require_grid(p, "phi");
  require_grid(t, "theta");
  if (p.shape(0) != t.shape(0) || p.shape(1) != t.shape(1))
    throw py::value_error("phi and theta must have the same shape, got " + shape_string(p) + " and " + shape_string(t));
  const rtsceres::python::DoubleArray r = as_double_array(reflectivity, "reflectivity");
  if (r.ndim() != 1 || static_cast<std::size_t>(r.shape(0)) != scene.mesh_count())
    throw py::value_error("reflectivity must hold one value per mesh (" + std::to_string(scene.mesh_count()) +
                          "), got shape " + shape_string(r));
  const py::ssize_t rows = p.shape(0), cols = p.shape(1);
  py::array_t<double> distance({rows, cols}), intensity({rows, cols}), points({rows, cols, py::ssize_t{3}});
  py::array_t<std::int32_t> geometry({rows, cols});
  const rtsceres::ScanBuffers out{distance.mutable_data(), geometry.mutable_data(), intensity.mutable_data(),
                                  points.mutable_data()};
  const rtsceres::ScanPointings pointings{p.data(), t.data(), static_cast<std::size_t>(rows),
                                          static_cast<std::size_t>(cols), packets_along_rows};
  // The model is copied while the GIL is held: another thread may change it while this one casts.
  const rtsceres::KinematicModel snapshot = model;
  {
    py::gil_scoped_release release;
    rtsceres::scan_edm(scene, snapshot, tool, pointings, r.data(), out, threads);
  }
  return py::make_tuple(distance, geometry, intensity, points);
}

}  // namespace

void bind_scan(py::module_& m) {
  auto ray_scene = py::reinterpret_borrow<py::class_<rtsceres::SceneGeometry>>(m.attr("RayScene"));
  ray_scene.def(
      "scan_edm", &scan_edm, "model"_a, "tool"_a, "phi"_a, "theta"_a, "reflectivity"_a, "packets_along_rows"_a = false,
      "threads"_a = 0,
      "The EDM ray of `tool` of the 2-joint `model` cast at every pointing of a grid of control readings "
      "(phi, theta) (rad, two arrays of one shape (rows, cols)): from the tool pose's translation t along "
      "its z axis (edm_point's line t + d z, eq. 11), made in C++ while they are cast, in packets of "
      "neighbouring pointings along the rows if `packets_along_rows` (e.g. azimuth steps of a grid whose "
      "rows step in phi) or along the columns. `reflectivity`: one value in [0, 1] per mesh. Returns "
      "(distance (rows, cols) m, the true distance from t along z, +inf for a miss; geometry (rows, cols) "
      "int32 mesh index, -1 for a miss; intensity (rows, cols) reflectivity x |cos| of the incidence angle, "
      "0 for a miss; points (rows, cols, 3) t + distance z, NaN for a miss). The hits are refined in double "
      "precision as `cast` refines them. The GIL is released while casting.");
}
