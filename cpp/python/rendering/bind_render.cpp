// Python bindings of the ray caster: a scene of triangle meshes (RayScene), its cast(), camera
// images (grey, traced and shaded in C++) and depth images. cast() holds the ray arrays it was given
// while the GIL is released (no other thread can free them) and checks each ray as the caster copies
// it into its packet, so a thread writing to those arrays meanwhile cannot slip a bad ray past the
// check.
#include <algorithm>
#include <cstdint>
#include <string>
#include <utility>
#include <vector>

#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include "numpy_convert.hpp"
#include "rendering/shading_convert.hpp"
#include "rtsceres/kinematics/kinematic_model.hpp"
#include "rtsceres/rendering/camera_rays.hpp"
#include "rtsceres/rendering/depth_image.hpp"
#include "rtsceres/rendering/image_render.hpp"
#include "rtsceres/rendering/ray_caster.hpp"
#include "rtsceres/rendering/scene_geometry.hpp"

namespace py = pybind11;
using namespace pybind11::literals;
using rtsceres::python::as_double_array;
using rtsceres::python::shape_string;
using rtsceres::python::to_points;

namespace {

using IndexArray = py::array_t<std::int64_t, py::array::c_style | py::array::forcecast>;

rtsceres::TriangleMesh to_mesh(py::handle item, std::size_t index) {
  const std::string name = "mesh " + std::to_string(index);
  py::tuple pair;
  try {
    pair = py::tuple(py::reinterpret_borrow<py::object>(item));
  } catch (py::error_already_set&) {
    throw py::type_error(name + " must be a pair (vertices (V, 3), triangles (T, 3))");
  }
  if (pair.size() != 2 && pair.size() != 3)
    throw py::type_error(name + " must be a pair (vertices (V, 3), triangles (T, 3)) or a triple with uv (V, 2)");
  rtsceres::TriangleMesh mesh;
  mesh.vertices = to_points<3>(pair[0], name + " vertices");
  if (pair.size() == 3 && !pair[2].is_none()) {
    mesh.uv = to_points<2>(pair[2], name + " uv");
    if (mesh.uv.cols() != mesh.vertices.cols())
      throw py::value_error(name + " has " + std::to_string(mesh.uv.cols()) + " texture coordinates for " +
                            std::to_string(mesh.vertices.cols()) + " vertices; give one (s, t) per vertex");
  }
  py::array raw = py::array::ensure(pair[1]);
  if (!raw || (raw.dtype().kind() != 'i' && raw.dtype().kind() != 'u'))
    throw py::type_error(name + " triangles must be an integer array of shape (T, 3)");
  IndexArray tri = IndexArray::ensure(raw);
  if (tri.ndim() != 2 || tri.shape(1) != 3)
    throw py::value_error(name + " triangles must have shape (T, 3), got " + shape_string(tri));
  mesh.triangles.resize(3, tri.shape(0));
  const std::int64_t n = mesh.vertices.cols();
  for (py::ssize_t t = 0; t < tri.shape(0); ++t)
    for (int k = 0; k < 3; ++k) {
      const std::int64_t i = tri.data()[3 * t + k];
      if (i < 0 || i >= n)
        throw py::value_error(name + ": triangle " + std::to_string(t) + " uses vertex " + std::to_string(i) +
                              " of " + std::to_string(n) + "; vertex indices must lie in [0, vertex count)");
      mesh.triangles(k, t) = static_cast<std::int32_t>(i);
    }
  return mesh;
}

rtsceres::BuildQuality to_build_quality(const std::string& name) {
  if (name == "low") return rtsceres::BuildQuality::low;
  if (name == "medium") return rtsceres::BuildQuality::medium;
  if (name == "high") return rtsceres::BuildQuality::high;
  throw py::value_error("build_quality must be 'low', 'medium' or 'high', got '" + name + "'");
}

void require_camera_call(const rtsceres::KinematicModel& model, int width, int height, const char* call) {
  if (model.dof() != 2)
    throw py::value_error(std::string(call) + " takes (phi, theta) and needs a 2-joint model; this model has " +
                          std::to_string(model.dof()) + " joints");
  if (width <= 0 || height <= 0)
    throw py::value_error(std::string(call) + ": the image size must be positive pixels, got " +
                          std::to_string(width) + " x " + std::to_string(height));
}

/// `out` if it is a writeable C-contiguous array of `dtype` T and shape `shape`, else a new one.
template <typename T>
py::array_t<T> given_or_new(py::handle out, const std::vector<py::ssize_t>& shape, const std::string& name) {
  if (out.is_none()) return py::array_t<T>(shape);
  if (!py::isinstance<py::array_t<T>>(out))
    throw py::value_error(name + " must be a numpy array of " + py::str(py::dtype::of<T>()).cast<std::string>());
  auto a = py::reinterpret_borrow<py::array_t<T>>(out);
  std::string wanted = "(";
  for (std::size_t i = 0; i < shape.size(); ++i) wanted += (i ? ", " : "") + std::to_string(shape[i]);
  wanted += shape.size() == 1 ? ",)" : ")";
  const bool same_shape = a.ndim() == static_cast<py::ssize_t>(shape.size()) &&
                          std::equal(shape.begin(), shape.end(), a.shape());
  if (!same_shape || !(a.flags() & py::array::c_style) || !a.writeable())
    throw py::value_error(name + " must be a writeable, C-contiguous array of shape " + wanted + ", got " +
                          shape_string(a));
  return a;
}

template <typename T>
py::array_t<T> image_buffer(py::object out, py::ssize_t h, py::ssize_t w, const char* name) {
  return given_or_new<T>(out, {h, w}, name);
}

/// The bytes an array spans, [first, last) (C-contiguous arrays: one block).
struct Span {
  const char* first;
  const char* last;
  std::string name;
};
Span span_of(const py::array& a, std::string name) {
  const char* p = static_cast<const char*>(a.data());
  return {p, p + a.nbytes(), std::move(name)};
}

/// Throws if two of `spans` share memory: an output written while an input or another output is
/// read there would give wrong values silently.
void require_disjoint(const std::vector<Span>& spans) {
  for (std::size_t i = 0; i < spans.size(); ++i)
    for (std::size_t j = i + 1; j < spans.size(); ++j)
      if (spans[i].first < spans[j].last && spans[j].first < spans[i].last && spans[i].first != spans[i].last &&
          spans[j].first != spans[j].last)
        throw py::value_error(spans[i].name + " and " + spans[j].name +
                              " share memory; pass separate arrays (e.g. the arrays a previous cast returned)");
}

/// (N, 3) rows of `obj` as a float64 C-contiguous array (a copy only if `obj` is not one already).
rtsceres::python::DoubleArray ray_rows(py::handle obj, const std::string& name) {
  auto a = as_double_array(obj, name);
  if (a.ndim() != 2 || a.shape(1) != 3)
    throw py::value_error(name + " must have shape (N, 3), got " + shape_string(a));
  return a;
}

/// RayScene.cast: the first hits of rays given as rows, into the caller's arrays if `out` is given.
auto cast_rows(const rtsceres::SceneGeometry& scene, py::object origins, py::object directions, int threads,
               py::object out) {
  const rtsceres::python::DoubleArray o = ray_rows(origins, "origins"), d = ray_rows(directions, "directions");
  const py::ssize_t n = o.shape(0);
  if (n != d.shape(0))
    throw py::value_error("origins and directions must hold the same number of rays, got " + std::to_string(n) +
                          " and " + std::to_string(d.shape(0)));
  py::object given[5] = {py::none(), py::none(), py::none(), py::none(), py::none()};
  if (!out.is_none()) {
    if (!py::isinstance<py::tuple>(out) || py::len(out) != 5)
      throw py::type_error("out must be a tuple of five arrays (distance, geometry, primitive, barycentric, "
                           "cosine), as cast returns them");
    for (int i = 0; i < 5; ++i) given[i] = out.cast<py::tuple>()[i];
  }
  py::array_t<double> distance = given_or_new<double>(given[0], {n}, "out[0] (distance)");
  py::array_t<std::int32_t> geometry = given_or_new<std::int32_t>(given[1], {n}, "out[1] (geometry)");
  py::array_t<std::int32_t> primitive = given_or_new<std::int32_t>(given[2], {n}, "out[2] (primitive)");
  py::array_t<double> barycentric = given_or_new<double>(given[3], {n, py::ssize_t{2}}, "out[3] (barycentric)");
  py::array_t<double> cosine = given_or_new<double>(given[4], {n}, "out[4] (cosine)");
  if (!out.is_none())
    require_disjoint({span_of(o, "origins"), span_of(d, "directions"), span_of(distance, "out[0] (distance)"),
                      span_of(geometry, "out[1] (geometry)"), span_of(primitive, "out[2] (primitive)"),
                      span_of(barycentric, "out[3] (barycentric)"), span_of(cosine, "out[4] (cosine)")});
  const rtsceres::RayHitBuffers buffers{distance.mutable_data(), geometry.mutable_data(), primitive.mutable_data(),
                                        barycentric.mutable_data(), cosine.mutable_data()};
  // The rays are read from the arrays themselves (held here, so they stay alive), each packet
  // checked as it is copied into the caster's own packet: the ray checked is the ray cast, even if
  // another thread writes to the arrays meanwhile. On a bad ray new output arrays are dropped, so
  // no partial result reaches the caller (given ones are then partly written).
  const double* op = o.data();
  const double* dp = d.data();
  {
    py::gil_scoped_release release;
    rtsceres::cast_rays_checked(scene, op, dp, static_cast<std::size_t>(n), buffers, threads);
  }
  return py::make_tuple(distance, geometry, primitive, barycentric, cosine);
}

/// RayScene.depth_image: depth (and mesh ids) only, into the caller's buffers if given.
py::tuple depth_image(const rtsceres::SceneGeometry& scene, const rtsceres::KinematicModel& model, double phi,
                      double theta, const std::string& tool, int width, int height, double du, double dv, int threads,
                      py::object out, py::object geometry_out, bool geometry) {
  require_camera_call(model, width, height, "depth_image");
  const double controls[2] = {phi, theta};
  const rtsceres::CameraView camera = rtsceres::CameraView::of(model, tool, controls);
  py::array_t<double> depth = image_buffer<double>(out, height, width, "out");
  py::object ids = py::none();
  rtsceres::DepthBuffers buffers{depth.mutable_data()};
  if (geometry || !geometry_out.is_none()) {
    py::array_t<std::int32_t> g = image_buffer<std::int32_t>(geometry_out, height, width, "geometry_out");
    buffers.geometry = g.mutable_data();
    ids = g;
  }
  {
    py::gil_scoped_release release;
    rtsceres::render_depth(scene, camera, width, height, du, dv, buffers, threads);
  }
  return py::make_tuple(depth, ids);
}

/// RayScene.render_grey: the grey image and, at the pixel centres, distance, depth and surface ids.
py::tuple render_grey(const rtsceres::SceneGeometry& scene, const rtsceres::KinematicModel& model, double phi,
                      double theta, const std::string& tool, int width, int height, py::object offsets,
                      py::object surfaces, double background, py::object lighting, double scale, int threads) {
  require_camera_call(model, width, height, "render_grey");
  const rtsceres::python::DoubleArray samples = as_double_array(offsets, "offsets");
  if (samples.ndim() != 2 || samples.shape(1) != 2 || samples.shape(0) < 1)
    throw py::value_error("render_grey: offsets must have shape (S, 2) with S >= 1, got " + shape_string(samples));
  std::vector<py::object> keep;
  const std::vector<rtsceres::SurfaceShading> table = rtsceres::python::to_shading_table(surfaces, keep);
  if (table.size() != scene.mesh_count())
    throw py::value_error("render_grey: " + std::to_string(table.size()) + " surfaces for a scene of " +
                          std::to_string(scene.mesh_count()) + " meshes; give one per mesh");
  rtsceres::LightingTerms terms;
  const bool lit = rtsceres::python::to_lighting_terms(lighting, terms);
  const double controls[2] = {phi, theta};
  const rtsceres::CameraView camera = rtsceres::CameraView::of(model, tool, controls);
  const py::ssize_t h = height, w = width;
  py::array_t<double> image({h, w}), distance({h, w}), depth({h, w});
  py::array_t<std::int32_t> hit({h, w});
  const rtsceres::GreyImageBuffers out{image.mutable_data(), distance.mutable_data(), depth.mutable_data(),
                                       hit.mutable_data()};
  {
    py::gil_scoped_release release;
    rtsceres::render_grey(scene, camera, width, height, samples.data(), static_cast<std::size_t>(samples.shape(0)),
                          table, background, lit ? &terms : nullptr, scale, out, threads);
  }
  return py::make_tuple(image, distance, depth, hit);
}


}  // namespace

void bind_render(py::module_& m) {
  py::class_<rtsceres::SceneGeometry>(
      m, "RayScene",
      "An immutable scene of triangle meshes for ray casting (Intel Embree, single precision, with "
      "every hit refined in double precision on its triangle). `meshes`: a sequence of (vertices (V, 3) "
      "float, triangles (T, 3) int) pairs, or (vertices, triangles, uv (V, 2) or None) triples with "
      "texture coordinates, in the reference frame (m); mesh i is geometry id i.")
      .def(py::init([](py::sequence meshes, const std::string& build_quality) {
             const rtsceres::BuildQuality quality = to_build_quality(build_quality);
             std::vector<rtsceres::TriangleMesh> converted;
             for (std::size_t i = 0; i < meshes.size(); ++i) converted.push_back(to_mesh(meshes[i], i));
             py::gil_scoped_release release;
             return std::make_unique<rtsceres::SceneGeometry>(std::move(converted), quality);
           }),
           "meshes"_a, "build_quality"_a = "high",
           "build_quality: 'high' (the default: a scene cast against many times), 'medium' (Embree's default; with "
           "the robust triangles of this scene Embree builds the same BVH for both) or 'low' (a quick build of a "
           "slower BVH: a scene that changes every frame). The hits are the same whichever is chosen.")
      .def_property_readonly("mesh_count", &rtsceres::SceneGeometry::mesh_count)
      .def_property_readonly("triangle_count", &rtsceres::SceneGeometry::triangle_count)
      .def("cast", &cast_rows,
          "origins"_a, "directions"_a, "threads"_a = 0, "out"_a = py::none(),
          "First hits of rays from `origins` along `directions` (both (N, 3); directions of any non-zero "
          "length). Returns (distance (N,) m along the unit direction, +inf for a miss; geometry (N,) int32 "
          "mesh index, -1 for a miss; primitive (N,) int32 triangle index, -1 for a miss; barycentric (N, 2) "
          "(b1, b2) with x = (1 - b1 - b2) v0 + b1 v1 + b2 v2; cosine (N,) |cos| of the incidence angle). "
          "Embree traverses in single precision; each hit is recomputed in double precision on its "
          "triangle (Moller-Trumbore), so origin + distance * unit direction lies on the surface to "
          "round-off. `threads` <= 0: one per hardware thread. `out`: the five arrays to write into instead of "
          "new ones (e.g. those a previous cast of as many rays returned: nothing allocated), each "
          "writeable, C-contiguous, of the dtype and shape above, sharing no memory with the rays or each other; "
          "they are returned. The GIL is released while casting.")
      .def(
          "cast_camera",
          [](const rtsceres::SceneGeometry& scene, const rtsceres::KinematicModel& model, double phi, double theta,
             const std::string& tool, int width, int height, double du, double dv, bool normals, int threads) {
            require_camera_call(model, width, height, "cast_camera");
            const double controls[2] = {phi, theta};
            // Made while the GIL is held: the rays read only this copy of the camera.
            const rtsceres::CameraView camera = rtsceres::CameraView::of(model, tool, controls);
            const py::ssize_t h = height, w = width;
            py::array_t<double> distance({h, w}), barycentric({h, w, py::ssize_t{2}}), cosine({h, w});
            py::array_t<std::int32_t> geometry({h, w}), primitive({h, w});
            py::array_t<double> texture({h, w, py::ssize_t{2}}), axial({h, w});
            py::object normal = py::none();
            double* normal_data = nullptr;
            if (normals) {
              py::array_t<double> n({h, w, py::ssize_t{3}});
              normal_data = n.mutable_data();
              normal = n;
            }
            const rtsceres::RayHitBuffers out{distance.mutable_data(), geometry.mutable_data(),
                                              primitive.mutable_data(), barycentric.mutable_data(),
                                              cosine.mutable_data(), texture.mutable_data(), normal_data};
            double* axial_data = axial.mutable_data();
            {
              py::gil_scoped_release release;
              rtsceres::cast_pixel_rays(scene, camera, width, height, du, dv, out, axial_data, threads);
            }
            return py::make_tuple(distance, geometry, primitive, barycentric, cosine, texture, normal, axial);
          },
          "model"_a, "phi"_a, "theta"_a, "tool"_a, "width"_a, "height"_a, "du"_a = 0.0, "dv"_a = 0.0,
          "normals"_a = false, "threads"_a = 0,
          "First hits of the view rays of camera `tool` of the 2-joint `model` at control readings (phi, theta) "
          "(rad), one per pixel of a width x height image, through pixel (column + du, row + dv): from the "
          "camera centre along the ray of backproject (eq. 12, 96; lens distortion removed), made in C++ while "
          "they are cast. Returns, each (height, width, ...): distance (m, +inf for a miss), geometry (int32, "
          "-1), primitive (int32, -1), barycentric (.., 2), cosine (|cos| of the incidence angle), texture "
          "(.., 2) the mesh's (s, t) at the hit (NaN for a miss or a mesh without uv), normal (.., 3) the unit "
          "triangle normal facing the camera if `normals` else None, axial (cosine of the ray to the principal "
          "axis: depth = distance * axial). The GIL is released while casting.")
      .def("render_grey", &render_grey, "model"_a, "phi"_a, "theta"_a, "tool"_a, "width"_a, "height"_a,
           "offsets"_a, "surfaces"_a, "background"_a, "lighting"_a = py::none(), "scale"_a = 1.0, "threads"_a = 0,
           "The grey image of camera `tool` (as cast_camera) with one ray per pixel and row (du, dv) of `offsets` "
           "(S, 2): clip(scale x the sum over the samples of what each ray shows, 0, 1), shaded as accumulate_grey "
           "does (`surfaces` one per mesh, `background`, `lighting` in its forms). Returns (image, distance, depth, "
           "hit), each (height, width): distance and depth at the pixel centres refined in double precision as "
           "cast_camera's (the same to double round-off), hit the mesh index (-1 for a miss). The rays are "
           "traced in 4 x 4 pixel tiles, packets of Embree's native width, and only what the shading needs is "
           "kept of each hit; a sample at offset (0, 0) is the refined pixel-centre cast, the other samples keep "
           "Embree's single-precision hits (relative error of their texture coordinates and distances below "
           "1e-5). The GIL is released while rendering.")
      .def("depth_image", &depth_image, "model"_a, "phi"_a, "theta"_a, "tool"_a, "width"_a, "height"_a, "du"_a = 0.0,
           "dv"_a = 0.0, "threads"_a = 0, "out"_a = py::none(), "geometry_out"_a = py::none(), "geometry"_a = false,
           "Depth only: (depth (height, width) m along the principal axis, +inf for a miss; geometry (height, width) "
           "int32 mesh index, -1 for a miss, if `geometry` or `geometry_out` else None) of the view rays of "
           "cast_camera, traced in packets of 4 x 4 pixels. `out` / `geometry_out`: float64 / int32 arrays of "
           "shape (height, width) to write into (no allocation). The depth is Embree's single-precision hit "
           "distance (relative error ~1e-6): for images; cast_camera refines every hit in double precision. The "
           "GIL is released while casting.");
}
