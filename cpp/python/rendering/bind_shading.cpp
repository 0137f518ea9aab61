// Python binding of the image shading: accumulate_grey adds what every pixel's hit shows into a
// caller-owned float64 image, reading the arrays cast_camera returned in place (no copies). The
// arrays must already have their exact dtype, shape and C order; the GIL is released while shading
// (this function holds every array it reads, so none can be freed meanwhile).
#include <cstdint>
#include <string>
#include <vector>

#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>

#include "numpy_convert.hpp"
#include "rendering/shading_convert.hpp"
#include "rtsceres/rendering/shading.hpp"

namespace py = pybind11;
using namespace pybind11::literals;
using rtsceres::python::shape_string;

namespace {

using Doubles = py::array_t<double, py::array::c_style>;
using Ints = py::array_t<std::int32_t, py::array::c_style>;

// `obj` as a C-ordered array of T with shape `shape` + `tail`, without conversion (null for None
// when `optional`).
template <typename Array>
const typename Array::value_type* exact(const py::object& obj, const std::vector<py::ssize_t>& shape,
                                        const std::string& name, bool optional, std::vector<py::object>& keep) {
  if (obj.is_none()) {
    if (optional) return nullptr;
    throw py::value_error("accumulate_grey: " + name + " is required");
  }
  if (!Array::check_(obj)) throw py::type_error("accumulate_grey: " + name + " must be a C-ordered array of its dtype");
  Array a = py::reinterpret_borrow<Array>(obj);
  bool same = a.ndim() == static_cast<py::ssize_t>(shape.size());
  for (std::size_t k = 0; same && k < shape.size(); ++k) same = a.shape(k) == shape[k];
  if (!same) throw py::value_error("accumulate_grey: " + name + " has shape " + shape_string(a));
  keep.push_back(a);
  return a.data();
}

}  // namespace

namespace rtsceres::python {
namespace {

rtsceres::SurfaceShading to_surface(py::handle item, std::vector<py::object>& keep) {
  const py::tuple t = py::tuple(py::reinterpret_borrow<py::object>(item));   // any sequence
  const std::string kind = t[0].cast<std::string>();
  rtsceres::SurfaceShading s;
  s.albedo = t[1].cast<double>();
  if (kind == "uniform") return s;
  if (kind == "checker") {
    s.kind = rtsceres::SurfaceShading::Kind::checker;
    s.columns = t[2].cast<std::int64_t>();
    s.rows = t[3].cast<std::int64_t>();
    s.dark = t[4].cast<double>();
    s.light = t[5].cast<double>();
    return s;
  }
  if (kind != "image") throw py::value_error("accumulate_grey: a surface is uniform, image or checker, got " + kind);
  s.kind = rtsceres::SurfaceShading::Kind::image;
  const py::object texels = t[2];
  if (!Doubles::check_(texels)) throw py::type_error("accumulate_grey: texels must be a C-ordered float64 array");
  Doubles a = py::reinterpret_borrow<Doubles>(texels);
  if (a.ndim() != 2) throw py::value_error("accumulate_grey: texels must have shape (H, W), got " + shape_string(a));
  s.texture_height = a.shape(0);
  s.texture_width = a.shape(1);
  s.texels = a.data();
  keep.push_back(a);
  return s;
}

}  // namespace

std::vector<SurfaceShading> to_shading_table(const py::handle& surfaces, std::vector<py::object>& keep) {
  std::vector<SurfaceShading> table;
  for (py::handle item : surfaces) table.push_back(to_surface(item, keep));
  return table;
}

bool to_lighting_terms(const py::object& lighting, LightingTerms& terms) {
  if (lighting.is_none()) return false;
  const py::tuple l = py::tuple(lighting);
  terms.ambient = l[0].cast<double>();
  terms.sun = l[1].cast<double>();
  const py::tuple sd = py::tuple(py::reinterpret_borrow<py::object>(l[2]));
  for (int k = 0; k < 3; ++k) terms.sun_direction[k] = sd[k].cast<double>();
  terms.headlight = l[3].cast<double>();
  terms.headlight_distance = l[4].is_none() ? 0.0 : l[4].cast<double>();
  return true;
}

}  // namespace rtsceres::python

namespace {

void accumulate_grey(const py::object& out, const py::object& hit, const py::object& texture,
                     const py::object& normal, const py::object& cosine, const py::object& distance,
                     const py::list& surfaces, double background, const py::object& lighting) {
  std::vector<py::object> keep;
  if (!Doubles::check_(out) || !py::reinterpret_borrow<py::array>(out).writeable())
    throw py::type_error("accumulate_grey: out must be a writeable C-ordered float64 array");
  Doubles image = py::reinterpret_borrow<Doubles>(out);
  std::vector<py::ssize_t> shape(image.shape(), image.shape() + image.ndim());
  std::vector<py::ssize_t> pairs = shape, triples = shape;
  pairs.push_back(2);
  triples.push_back(3);
  rtsceres::HitBuffers hits;
  hits.hit = exact<Ints>(hit, shape, "hit", false, keep);
  hits.texture = exact<Doubles>(texture, pairs, "texture", true, keep);
  hits.normal = exact<Doubles>(normal, triples, "normal", true, keep);
  hits.cosine = exact<Doubles>(cosine, shape, "cosine", true, keep);
  hits.distance = exact<Doubles>(distance, shape, "distance", true, keep);
  const std::vector<rtsceres::SurfaceShading> table = rtsceres::python::to_shading_table(surfaces, keep);
  rtsceres::LightingTerms terms;
  const bool lit = rtsceres::python::to_lighting_terms(lighting, terms);
  double* data = image.mutable_data();
  const std::size_t n = static_cast<std::size_t>(image.size());
  py::gil_scoped_release release;
  rtsceres::accumulate_grey(table, background, lit ? &terms : nullptr, hits, n, data);
}

}  // namespace

void bind_shading(py::module_& m) {
  m.def("accumulate_grey", &accumulate_grey, "out"_a, "hit"_a, "texture"_a, "normal"_a, "cosine"_a, "distance"_a,
        "surfaces"_a, "background"_a, "lighting"_a = py::none(),
        "out += what each pixel shows, grey: `background` where hit is -1, else the albedo x texture of "
        "surfaces[hit], times the irradiance of `lighting` if given (the background is not lit). out: float64 "
        "(S) C-ordered, written in place; hit int32 (S); texture (S + (2,)), normal (S + (3,)), cosine and "
        "distance (S) float64 as cast_camera returns them, None where nothing needs them. surfaces: one tuple "
        "per surface, (\"uniform\", albedo), (\"image\", albedo, texels float64 (H, W)) (bilinear between texel "
        "centres, clamped) or (\"checker\", albedo, columns, rows, dark, light). lighting: (ambient, sun, "
        "(sx, sy, sz) unit towards the sun, headlight, headlight_distance or None). The same operations as "
        "the numpy shading, so both agree to round-off. The GIL is released while shading.");
}
