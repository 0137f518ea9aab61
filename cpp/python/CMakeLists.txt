find_package(Python 3.9 REQUIRED COMPONENTS Interpreter Development.Module)
find_package(pybind11 CONFIG REQUIRED)

# Thin bindings in the library's folders, one bind_<part>.cpp per part, registered in module.cpp.
pybind11_add_module(_core MODULE
  module.cpp
  # kinematics: transforms and DH joints, rotations, KinematicModel, aiming and projection
  kinematics/bind_transforms.cpp
  kinematics/bind_rotations.cpp
  kinematics/bind_model.cpp
  kinematics/bind_aiming.cpp
  # sensors: camera intrinsics and lens distortion, encoder and EDM reading errors
  sensors/bind_camera.cpp
  sensors/bind_sensor_errors.cpp
  # extraction: plane, circle and line fits, Kabsch, extract_protocol
  extraction/bind_geometry.cpp
  extraction/bind_extraction.cpp
  # refinement: optimize_points, group_positions, OptimizeOptions and OptimizeResult
  refinement/bind_optimize.cpp
  refinement/bind_options.cpp
  # rendering: RayScene and its cast, EDM scans, the shading of images
  rendering/bind_render.cpp
  rendering/bind_scan.cpp
  rendering/bind_shading.cpp
)
# numpy_convert.hpp and refinement/bind_options.hpp from any folder.
target_include_directories(_core PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(_core PRIVATE rtsceres::rtsceres)
target_compile_options(_core PRIVATE $<$<CXX_COMPILER_ID:GNU,Clang>:-Wall -Wextra>)
install(TARGETS _core LIBRARY DESTINATION rtsceres COMPONENT python)
