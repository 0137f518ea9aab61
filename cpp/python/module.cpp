// rtsceres._core: the C++ kernel bound to Python. Each area lives in its own bind_<area>.cpp.
#include <pybind11/pybind11.h>

namespace py = pybind11;

void bind_transforms(py::module_& m);
void bind_rotations(py::module_& m);
void bind_model(py::module_& m);
void bind_geometry(py::module_& m);
void bind_extraction(py::module_& m);
void bind_aiming(py::module_& m);
void bind_optimize(py::module_& m);
void bind_render(py::module_& m);

PYBIND11_MODULE(_core, m) {
  m.doc() = "C++ core of rtsceres: transforms, DH kinematics, geometric extraction, optimisation and ray casting.";
  bind_transforms(m);
  bind_rotations(m);
  bind_model(m);
  bind_geometry(m);
  bind_extraction(m);
  bind_aiming(m);
  bind_optimize(m);
  bind_render(m);
}
