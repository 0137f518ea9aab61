# Installs the rtsceres build tree into a scratch prefix, then configures, builds and runs
# tests/consumer against it with find_package(rtsceres). Called by ctest (consumer_find_package).
file(REMOVE_RECURSE ${WORK_DIR})
set(prefix ${WORK_DIR}/prefix)

function(run)
  execute_process(COMMAND ${ARGN} RESULT_VARIABLE rc OUTPUT_VARIABLE out ERROR_VARIABLE err)
  if(NOT rc EQUAL 0)
    message(FATAL_ERROR "command failed (${rc}): ${ARGN}\n${out}\n${err}")
  endif()
  message(STATUS "${out}")
endfunction()

run(${CMAKE_COMMAND} --install ${RTSCERES_BUILD_DIR} --prefix ${prefix} --component devel)
run(${CMAKE_COMMAND} -S ${CONSUMER_SOURCE_DIR} -B ${WORK_DIR}/build -G ${CMAKE_GENERATOR}
    -DCMAKE_PREFIX_PATH=${prefix} -DCMAKE_BUILD_TYPE=Release)
run(${CMAKE_COMMAND} --build ${WORK_DIR}/build)
find_program(consumer NAMES rtsceres_consumer PATHS ${WORK_DIR}/build NO_DEFAULT_PATH REQUIRED)
run(${consumer})
