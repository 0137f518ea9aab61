find_package(GTest REQUIRED)
include(GoogleTest)

set(RTSCERES_GTESTS
  test_transforms
  test_kinematic_model
  test_pose_kernel
  test_sincos
  test_plane_fit
  test_circle_fit
  test_line_constellation
  test_kabsch
  test_extraction
  test_aiming
  test_optimize
  test_optimize_cost
  test_normal_equations
  test_sensor_model
  test_ray_caster
  test_edm_scan
  test_camera_rays
  test_depth_image
  test_ray_lanes
  test_ray_lanes_image
  test_shading
)
foreach(name IN LISTS RTSCERES_GTESTS)
  add_executable(${name} ${name}.cpp)
  target_link_libraries(${name} PRIVATE rtsceres::rtsceres GTest::gtest_main)
  # Internal headers (cpp/src/<area>/) are tested directly where no public function exposes them.
  target_include_directories(${name} PRIVATE ${PROJECT_SOURCE_DIR}/cpp/src)
  target_compile_options(${name} PRIVATE $<$<CXX_COMPILER_ID:GNU,Clang>:-Wall -Wextra>)
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60)
endforeach()
# GradientChecker and the cost functions of the refinement need Ceres itself.
target_link_libraries(test_optimize PRIVATE Ceres::ceres)
target_link_libraries(test_optimize_cost PRIVATE Ceres::ceres)
target_link_libraries(test_normal_equations PRIVATE Ceres::ceres)

# Every installed header must compile on its own: one translation unit per header, in every
# area folder (rtsceres/kinematics/so3.hpp) and at the top (rtsceres/errors.hpp).
file(GLOB_RECURSE RTSCERES_PUBLIC_HEADERS RELATIVE ${PROJECT_SOURCE_DIR}/cpp/include
  CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/cpp/include/rtsceres/*.hpp)
set(header_sources "")
foreach(header IN LISTS RTSCERES_PUBLIC_HEADERS)
  string(MAKE_C_IDENTIFIER ${header} stem)
  set(source ${CMAKE_CURRENT_BINARY_DIR}/self_contained/${stem}.cpp)
  file(WRITE ${source}.in "#include <${header}>\n#include <${header}>  // include guard\n")
  configure_file(${source}.in ${source} COPYONLY)
  list(APPEND header_sources ${source})
endforeach()
add_library(rtsceres_headers_self_contained OBJECT EXCLUDE_FROM_ALL ${header_sources})
target_link_libraries(rtsceres_headers_self_contained PRIVATE rtsceres::rtsceres)
add_test(NAME headers_self_contained
  COMMAND ${CMAKE_COMMAND} --build ${CMAKE_BINARY_DIR} --target rtsceres_headers_self_contained)

# The AVX2 / AVX-512 variants of the pose kernel leak no code into other callers (see the script).
get_target_property(rtsceres_definitions rtsceres COMPILE_DEFINITIONS)
if("RTSCERES_X86_KERNELS=1" IN_LIST rtsceres_definitions)
  add_test(NAME isa_variants_export_only_their_entry
    COMMAND ${CMAKE_COMMAND} -DNM=${CMAKE_NM} -DLIBRARY=$<TARGET_FILE:rtsceres>
      -P ${CMAKE_CURRENT_SOURCE_DIR}/check_isa_isolation.cmake)
endif()

# A downstream CMake project finds the installed package and links rtsceres::rtsceres.
add_test(NAME consumer_find_package
  COMMAND ${CMAKE_COMMAND}
    -DRTSCERES_BUILD_DIR=${CMAKE_BINARY_DIR}
    -DCONSUMER_SOURCE_DIR=${PROJECT_SOURCE_DIR}/tests/consumer
    -DWORK_DIR=${CMAKE_CURRENT_BINARY_DIR}/consumer
    -DCMAKE_GENERATOR=${CMAKE_GENERATOR}
    -P ${PROJECT_SOURCE_DIR}/tests/consumer/run_consumer_test.cmake)
set_tests_properties(consumer_find_package PROPERTIES TIMEOUT 600)
