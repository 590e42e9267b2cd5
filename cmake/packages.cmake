# The optional parts and what they need: scripts/packages.txt names each part's Debian
# packages, and a part whose dependency is missing is left out with a sentence that
# names them (an error with BMPC_REQUIRE_ALL, the scripts' setting).

file(STRINGS ${PROJECT_SOURCE_DIR}/scripts/packages.txt bmpc_package_lines REGEX "^[a-z0-9-]+( \\[[a-z0-9]+\\])?: ")
foreach(line IN LISTS bmpc_package_lines)
  string(REGEX MATCH "^([a-z0-9-]+)( \\[([a-z0-9]+)\\])?: (.*)$" matched "${line}")
  set(bmpc_packages_${CMAKE_MATCH_1} "${CMAKE_MATCH_4}")
endforeach()

# The option that leaves a part out, where there is one.
set(bmpc_part_option_examples BMPC_BUILD_EXAMPLES)
set(bmpc_part_option_mujoco BMPC_BUILD_MUJOCO)
set(bmpc_part_option_render BMPC_RENDER)
set(bmpc_part_option_mpi BMPC_MPI)
set(bmpc_part_option_tests BMPC_BUILD_TESTS)
set(bmpc_part_option_benchmarks BMPC_BUILD_BENCHMARKS)

# `what` (a package or program) of `part` is missing: an error with BMPC_REQUIRE_ALL, a
# message that the part is left out otherwise; either names the Debian packages.
function(bmpc_part_missing part what)
  if(NOT DEFINED bmpc_packages_${part})
    message(FATAL_ERROR "bmpc: no part '${part}' in scripts/packages.txt")
  endif()
  set(install "Debian: apt-get install ${bmpc_packages_${part}}")
  if(BMPC_REQUIRE_ALL)
    set(leave_out "")
    if(DEFINED bmpc_part_option_${part})
      set(leave_out ", or configure with -D${bmpc_part_option_${part}}=OFF to leave the part out")
    endif()
    message(FATAL_ERROR "bmpc: ${what} not found, which the ${part} part needs (BMPC_REQUIRE_ALL is on). "
      "${install}${leave_out}.")
  endif()
  message(STATUS "bmpc: ${what} not found: the ${part} part is left out (${install})")
endfunction()

# find_package(package ARGN) for `part`.
macro(bmpc_find_optional part package)
  find_package(${package} ${ARGN} QUIET)
  if(NOT ${package}_FOUND)
    bmpc_part_missing(${part} ${package})
  endif()
endmacro()

# find_program(var name ARGN) for `part`.
macro(bmpc_find_program part var name)
  find_program(${var} ${name} ${ARGN})
  if(NOT ${var})
    bmpc_part_missing(${part} "the program ${name}")
  endif()
endmacro()
