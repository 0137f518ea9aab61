include(GNUInstallDirs)
include(CMakePackageConfigHelpers)

# One source file per concept, in one folder per area; the header of the same name in
# include/rtsceres/<area>/ is its public interface, headers beside the sources are internal.
set(RTSCERES_SOURCES
  # kinematics: transforms, rotations, DH links, the model's poses and points, aiming (eq. 1-12, 83-96)
  src/kinematics/transforms.cpp
  src/kinematics/so3.cpp
  src/kinematics/edm_frame.cpp
  src/kinematics/dh.cpp
  src/kinematics/kinematic_model.cpp
  src/kinematics/pose_kernel.cpp
  src/kinematics/two_joint_kernel_generic.cpp
  src/kinematics/spherical_model.cpp
  src/kinematics/aiming.cpp
  # sensors: the camera, its lens distortion, encoder and EDM reading errors
  src/sensors/camera.cpp
  src/sensors/lens_distortion.cpp
  src/sensors/sensor_corrections.cpp
  src/sensors/reading_inverse_generic.cpp
  # linear algebra: the SVDs of the fits and of the refinement's diagnostics, compiled once
  src/linear_algebra/jacobi_svd.cpp
  # extraction: the geometric start model from circles, planes and lines (Sec. 4.2)
  src/extraction/plane_fit.cpp
  src/extraction/circle_fit.cpp
  src/extraction/line_constellation.cpp
  src/extraction/kabsch.cpp
  src/extraction/extraction.cpp
  # refinement: optimize() by bounded nonlinear least squares, one file per stage (Sec. 4.3)
  src/refinement/optimize.cpp
  src/refinement/optimize_options.cpp
  src/refinement/weighting.cpp
  src/refinement/sensor_plan.cpp
  src/refinement/parameter_blocks.cpp
  src/refinement/gauge.cpp
  src/refinement/residual_groups.cpp
  src/refinement/sensor_identification.cpp
  src/refinement/covariance.cpp
  src/refinement/optimize_cost.cpp
  src/refinement/position_gram.cpp
  src/refinement/normal_equations.cpp
  src/refinement/gram_update_generic.cpp
  # rendering: the Embree scene, its ray caster, EDM scans, the rays of camera pixels and depth images
  src/rendering/scene_geometry.cpp
  src/rendering/ray_caster.cpp
  src/rendering/edm_scan.cpp
  src/rendering/camera_rays.cpp
  src/rendering/depth_image.cpp
  src/rendering/shading.cpp
  src/rendering/image_render.cpp
  src/rendering/ray_lanes.cpp
  src/rendering/ray_lanes_generic.cpp
)

add_library(rtsceres STATIC ${RTSCERES_SOURCES})
add_library(rtsceres::rtsceres ALIAS rtsceres)

# Instruction-set variants of the two-joint pose kernel, the reading inversion, the Gram update
# and the lane kernels of ray packets, each beside the code it serves, compiled for its ISA and
# called only on CPUs that run it (kinematics/pose_kernel.cpp and rendering/ray_lanes.cpp
# ask the CPU at run time), so the library stays portable to any
# x86-64 while using AVX2 / AVX-512 where present.
if(CMAKE_SYSTEM_PROCESSOR MATCHES "^(x86_64|AMD64|amd64)$" AND CMAKE_CXX_COMPILER_ID MATCHES "^(GNU|Clang)$")
  target_sources(rtsceres PRIVATE src/kinematics/two_joint_kernel_avx2.cpp src/kinematics/two_joint_kernel_avx512.cpp
                                  src/sensors/reading_inverse_avx2.cpp src/refinement/gram_update_avx2.cpp
                                  src/refinement/moment_rows_avx2.cpp src/rendering/ray_lanes_avx2.cpp)
  # fp-contract: the series' multiply-adds become FMAs (the standard mode, -std=c++17, keeps them apart).
  set_source_files_properties(src/sensors/reading_inverse_avx2.cpp src/refinement/gram_update_avx2.cpp
    src/refinement/moment_rows_avx2.cpp PROPERTIES COMPILE_OPTIONS "-mavx2;-mfma;-ffp-contract=fast")
  set_source_files_properties(src/kinematics/two_joint_kernel_avx2.cpp PROPERTIES COMPILE_OPTIONS "-mavx2;-mfma")
  # No FMA: the ray lanes give the generic variant's bits.
  set_source_files_properties(src/rendering/ray_lanes_avx2.cpp PROPERTIES COMPILE_OPTIONS "-mavx2;-ffp-contract=off")
  set_source_files_properties(src/kinematics/two_joint_kernel_avx512.cpp
    PROPERTIES COMPILE_OPTIONS "-mavx512f;-mavx2;-mfma")
  target_compile_definitions(rtsceres PRIVATE RTSCERES_X86_KERNELS=1)
endif()
# The casters' per-lane square roots: without errno (which nothing reads) std::sqrt is one
# instruction and their loops over a packet's lanes vectorise; the results are the same bits.
if(CMAKE_CXX_COMPILER_ID MATCHES "^(GNU|Clang)$")
  set_property(SOURCE src/rendering/ray_caster.cpp src/rendering/edm_scan.cpp src/rendering/image_render.cpp
               src/rendering/camera_rays.cpp
               APPEND PROPERTY COMPILE_OPTIONS "-fno-math-errno")
endif()
target_compile_features(rtsceres PUBLIC cxx_std_17)
set_target_properties(rtsceres PROPERTIES POSITION_INDEPENDENT_CODE ON CXX_EXTENSIONS OFF)
target_include_directories(rtsceres PUBLIC
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
  $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
# Internal headers are included by their area, "kinematics/sincos.hpp"; they are not installed.
target_include_directories(rtsceres PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/src)
target_link_libraries(rtsceres PUBLIC Eigen3::Eigen PRIVATE Ceres::ceres embree)
target_compile_options(rtsceres PRIVATE $<$<CXX_COMPILER_ID:GNU,Clang>:-Wall -Wextra -Wpedantic>)

# Installed C++ package: headers, library and an exported config for find_package(rtsceres).
install(DIRECTORY include/ DESTINATION ${CMAKE_INSTALL_INCLUDEDIR} COMPONENT devel)
install(TARGETS rtsceres EXPORT rtsceresTargets
  ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR} COMPONENT devel
  LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR} COMPONENT devel
  INCLUDES DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
set(RTSCERES_CMAKE_DIR ${CMAKE_INSTALL_LIBDIR}/cmake/rtsceres)
install(EXPORT rtsceresTargets NAMESPACE rtsceres:: DESTINATION ${RTSCERES_CMAKE_DIR} COMPONENT devel)
configure_package_config_file(${PROJECT_SOURCE_DIR}/cmake/rtsceresConfig.cmake.in
  ${CMAKE_CURRENT_BINARY_DIR}/rtsceresConfig.cmake INSTALL_DESTINATION ${RTSCERES_CMAKE_DIR})
write_basic_package_version_file(${CMAKE_CURRENT_BINARY_DIR}/rtsceresConfigVersion.cmake
  VERSION ${PROJECT_VERSION} COMPATIBILITY SameMinorVersion)
install(FILES ${CMAKE_CURRENT_BINARY_DIR}/rtsceresConfig.cmake ${CMAKE_CURRENT_BINARY_DIR}/rtsceresConfigVersion.cmake
  DESTINATION ${RTSCERES_CMAKE_DIR} COMPONENT devel)
