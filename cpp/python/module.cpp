// rtsceres._core: the C++ kernel bound to Python. The bindings follow the library's areas, one
// folder each (kinematics/, sensors/, extraction/, refinement/, rendering/), one bind_<part>.cpp
// per part. They are registered in this order because a class must be known before a signature
// names it (KinematicModel's constructor takes DHJoint, CameraIntrinsics, EncoderError, EdmError)
// and the type stub lists the classes in registration order.
#include <pybind11/pybind11.h>

namespace py = pybind11;

void bind_transforms(py::module_& m);     // kinematics/bind_transforms.cpp
void bind_rotations(py::module_& m);      // kinematics/bind_rotations.cpp
void bind_dh_joint(py::module_& m);       // kinematics/bind_transforms.cpp
void bind_camera(py::module_& m);         // sensors/bind_camera.cpp
void bind_sensor_errors(py::module_& m);  // sensors/bind_sensor_errors.cpp
void bind_model(py::module_& m);          // kinematics/bind_model.cpp
void bind_geometry(py::module_& m);       // extraction/bind_geometry.cpp
void bind_extraction(py::module_& m);     // extraction/bind_extraction.cpp
void bind_aiming(py::module_& m);         // kinematics/bind_aiming.cpp
void bind_optimize(py::module_& m);       // refinement/bind_optimize.cpp
void bind_render(py::module_& m);         // rendering/bind_render.cpp
void bind_scan(py::module_& m);           // rendering/bind_scan.cpp (methods of RayScene)
void bind_shading(py::module_& m);        // rendering/bind_shading.cpp

PYBIND11_MODULE(_core, m) {
  m.doc() = "C++ core of rtsceres: transforms, DH kinematics, geometric extraction, optimisation and ray casting.";
  bind_transforms(m);
  bind_rotations(m);
  bind_dh_joint(m);
  bind_camera(m);
  bind_sensor_errors(m);
  bind_model(m);
  bind_geometry(m);
  bind_extraction(m);
  bind_aiming(m);
  bind_optimize(m);
  bind_render(m);
  bind_scan(m);
  bind_shading(m);
}
