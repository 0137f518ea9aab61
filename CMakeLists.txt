cmake_minimum_required(VERSION 3.18...3.31)
project(rtsceres VERSION 0.1.0 DESCRIPTION "Forward-kinematics models of robotic total stations" LANGUAGES CXX)

option(RTSCERES_BUILD_TESTS "Build the C++ tests (GoogleTest) and register them with ctest" OFF)
option(RTSCERES_BUILD_PYTHON "Build the pybind11 extension rtsceres._core" ${SKBUILD})

if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(Ceres 2.1 REQUIRED)
find_package(embree 3 REQUIRED)   # ray casting of scene geometry (Debian: libembree-dev)

add_subdirectory(cpp)

if(RTSCERES_BUILD_PYTHON)
  add_subdirectory(cpp/python)
endif()

if(RTSCERES_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests/cpp)
endif()
