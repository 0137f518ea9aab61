# The instruction-set variants of the pose kernel (cpp/src/kinematics/two_joint_kernel_avx*.cpp), of
# the reading inversion (cpp/src/sensors/reading_inverse_avx2.cpp), of the Gram update
# (cpp/src/refinement/gram_update_avx2.cpp), of the moments' row products
# (cpp/src/refinement/moment_rows_avx2.cpp) and of the ray lanes
# (cpp/src/rendering/ray_lanes_avx2.cpp) may define one external symbol each: their
# entry point. Anything else with external linkage (an inline
# function or template instance emitted as a weak/COMDAT symbol) compiled for AVX2 or AVX-512
# could be chosen by the linker for every caller, which would then crash on CPUs without those
# instructions. Called by ctest (isa_variants_export_only_their_entry) with NM and LIBRARY.
execute_process(COMMAND ${NM} --defined-only ${LIBRARY} RESULT_VARIABLE rc OUTPUT_VARIABLE out ERROR_VARIABLE err)
if(NOT rc EQUAL 0)
  message(FATAL_ERROR "${NM} failed on ${LIBRARY}: ${err}")
endif()
string(REPLACE "\n" ";" lines "${out}")
set(member "")
set(found "")
set(bad "")
foreach(line IN LISTS lines)
  if(line MATCHES "^([^ ]+\\.o(bj)?):$")
    set(member "${CMAKE_MATCH_1}")
    continue()
  endif()
  if(member MATCHES "two_joint_kernel_(avx2|avx512)")
    set(entry "two_joint_poses_${CMAKE_MATCH_1}")
    list(APPEND found "two_joint_kernel_${CMAKE_MATCH_1}")
  elseif(member MATCHES "reading_inverse_(avx2)")
    set(entry "invert_readings_${CMAKE_MATCH_1}")
    list(APPEND found "reading_inverse_${CMAKE_MATCH_1}")
  elseif(member MATCHES "ray_lanes_(avx2)")
    set(entry "${CMAKE_MATCH_1}_lane_kernels")
    list(APPEND found "ray_lanes_${CMAKE_MATCH_1}")
  elseif(member MATCHES "gram_update_(avx2)")
    set(entry "gram_update_${CMAKE_MATCH_1}")
    list(APPEND found "gram_update_${CMAKE_MATCH_1}")
  elseif(member MATCHES "moment_rows_(avx2)")
    set(entry "moment_rows_${CMAKE_MATCH_1}")
    list(APPEND found "moment_rows_${CMAKE_MATCH_1}")
  else()
    continue()
  endif()
  # "<address> <type> <name>": lower-case types are local, except the GNU unique 'u' and the
  # weak 'v' / 'w'.
  if(line MATCHES "^[0-9a-fA-F]* *([A-Za-z]) (.+)$")
    set(type "${CMAKE_MATCH_1}")
    set(name "${CMAKE_MATCH_2}")
    # DW.ref.__gxx_personality_v0: the exception-handling personality pointer, data that is the
    # same in every translation unit.
    if(type MATCHES "^[A-Zuvw]$" AND NOT name MATCHES "${entry}" AND NOT name MATCHES "^DW\\.ref\\.")
      list(APPEND bad "${member}: ${type} ${name}")
    endif()
  endif()
endforeach()
list(REMOVE_DUPLICATES found)
foreach(object two_joint_kernel_avx2 two_joint_kernel_avx512 reading_inverse_avx2 gram_update_avx2
               moment_rows_avx2 ray_lanes_avx2)
  if(NOT object IN_LIST found)
    message(FATAL_ERROR "no ${object} object in ${LIBRARY}; was it renamed?")
  endif()
endforeach()
if(bad)
  list(JOIN bad "\n  " text)
  message(FATAL_ERROR "ISA variants define external symbols besides their entry point:\n  ${text}")
endif()
message(STATUS "two_joint_kernel_avx2 / avx512, reading_inverse_avx2, gram_update_avx2, moment_rows_avx2 and ray_lanes_avx2 "
               "export only their entry points")
