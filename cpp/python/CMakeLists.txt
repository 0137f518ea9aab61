find_package(Python 3.9 REQUIRED COMPONENTS Interpreter Development.Module)
find_package(pybind11 CONFIG REQUIRED)

# Thin bindings: one bind_<area>.cpp per area, registered in module.cpp.
pybind11_add_module(_core MODULE
  module.cpp
  bind_transforms.cpp
  bind_rotations.cpp
  bind_model.cpp
  bind_geometry.cpp
  bind_extraction.cpp
  bind_aiming.cpp
  bind_optimize.cpp
  bind_options.cpp
  bind_render.cpp
)
target_link_libraries(_core PRIVATE rtsceres::rtsceres)
target_compile_options(_core PRIVATE $<$<CXX_COMPILER_ID:GNU,Clang>:-Wall -Wextra>)
install(TARGETS _core LIBRARY DESTINATION rtsceres COMPONENT python)
