# A downstream project: what a C++ user of the installed rtsceres writes.
cmake_minimum_required(VERSION 3.18...3.31)
project(rtsceres_consumer LANGUAGES CXX)
find_package(rtsceres 0.1 REQUIRED)
add_executable(rtsceres_consumer main.cpp)
target_link_libraries(rtsceres_consumer PRIVATE rtsceres::rtsceres)
