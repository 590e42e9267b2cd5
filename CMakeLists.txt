cmake_minimum_required(VERSION 3.20)
project(bmpc
  VERSION 0.1.0
  DESCRIPTION "Bootstrapped Model Predictive Control as a header-only C++20 library"
  LANGUAGES CXX)

# Tests, examples and benchmarks default to ON only when bmpc is the top-level project,
# so that add_subdirectory(bmpc) in another project builds nothing extra.
set(bmpc_is_top_level OFF)
if(CMAKE_SOURCE_DIR STREQUAL PROJECT_SOURCE_DIR)
  set(bmpc_is_top_level ON)
endif()

option(BMPC_BUILD_TESTS "Build the bmpc unit tests" ${bmpc_is_top_level})
option(BMPC_BUILD_EXAMPLES "Build the bmpc examples" ${bmpc_is_top_level})
option(BMPC_BUILD_BENCHMARKS "Build the bmpc benchmarks" ${bmpc_is_top_level})
option(BMPC_NATIVE "Compile the tests, examples and benchmarks with -march=native (OFF: for another computer)" ON)
option(BMPC_INSTALL "Generate the install target" ${bmpc_is_top_level})
option(BMPC_SANITIZE "Build everything here with AddressSanitizer, UndefinedBehaviorSanitizer and Eigen's assertions" OFF)
option(BMPC_BUILD_FUZZERS "Build the libFuzzer targets (needs clang)" OFF)
option(BMPC_REQUIRE_ALL "Fail the configure when a dependency of an optional part is missing (CI)" OFF)

if(bmpc_is_top_level AND NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

include(cmake/packages.cmake)
find_package(Eigen3 3.4 NO_MODULE QUIET)
if(NOT Eigen3_FOUND)
  message(FATAL_ERROR "bmpc: Eigen 3.4 not found, the library's one dependency. Debian: apt-get install ${bmpc_packages_core}")
endif()
include(GNUInstallDirs)

add_library(bmpc INTERFACE)
add_library(bmpc::bmpc ALIAS bmpc)
target_compile_features(bmpc INTERFACE cxx_std_20)
target_include_directories(bmpc INTERFACE
  $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}/include>
  $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_link_libraries(bmpc INTERFACE Eigen3::Eigen)

if(BMPC_INSTALL)
  include(CMakePackageConfigHelpers)
  set(bmpc_cmake_dir ${CMAKE_INSTALL_DATADIR}/cmake/bmpc)

  install(DIRECTORY include/bmpc DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
  install(TARGETS bmpc EXPORT bmpcTargets)
  install(EXPORT bmpcTargets NAMESPACE bmpc:: DESTINATION ${bmpc_cmake_dir})

  configure_package_config_file(cmake/bmpcConfig.cmake.in
    ${PROJECT_BINARY_DIR}/bmpcConfig.cmake
    INSTALL_DESTINATION ${bmpc_cmake_dir})
  # Header-only: the same package serves every architecture.
  write_basic_package_version_file(${PROJECT_BINARY_DIR}/bmpcConfigVersion.cmake
    COMPATIBILITY SameMinorVersion
    ARCH_INDEPENDENT)
  install(FILES
    ${PROJECT_BINARY_DIR}/bmpcConfig.cmake
    ${PROJECT_BINARY_DIR}/bmpcConfigVersion.cmake
    DESTINATION ${bmpc_cmake_dir})
endif()

# Programs built here (tests, examples, benchmarks): GCC 12 reports known false
# positives from inside Eigen's inlined kernels (a 1-row assignment, the matrix-vector
# loop, a packet load on a fixed-size vector assigned to a run-time-sized column) and
# from its own AVX-512 intrinsics header (`__Y = __Y`, GCC bug 105593, fixed in GCC 13);
# for GCC before 13 those warnings are switched off (the sanitizer build checks bounds
# at run time).
add_library(bmpc_build_options INTERFACE)
set(bmpc_old_gcc "$<AND:$<CXX_COMPILER_ID:GNU>,$<VERSION_LESS:$<CXX_COMPILER_VERSION>,13>>")
target_compile_options(bmpc_build_options INTERFACE
  "$<${bmpc_old_gcc}:-Wno-stringop-overflow;-Wno-array-bounds;-Wno-aggressive-loop-optimizations;-Wno-maybe-uninitialized;-Wno-uninitialized>")
# They run where they are built (BMPC_NATIVE): use the whole instruction set (AVX-512
# here is 4x SSE2).
# -O3 for the programs, examples and benchmarks (what a user runs and measures: -O2 plans
# about a fifth slower). The test programs (target property BMPC_TEST_PROGRAM) build at
# -O2, which compiles an agent in two thirds of the time; the sanitizer build checks
# memory and undefined behaviour, not speed, and builds everything at -O1, as the
# sanitizers' documentation advises (docs/performance.md, "Build time").
define_property(TARGET PROPERTY BMPC_TEST_PROGRAM INHERITED
  BRIEF_DOCS "A test program of this project (built at the tests' optimisation level)"
  FULL_DOCS "Set on the tests/ folder; its targets inherit it.")
set(bmpc_program_optimization -O3)
set(bmpc_test_optimization -O2)
if(BMPC_SANITIZE)
  set(bmpc_program_optimization -O1)
  set(bmpc_test_optimization -O1)
endif()
target_compile_options(bmpc_build_options INTERFACE
  "$<IF:$<BOOL:$<TARGET_PROPERTY:BMPC_TEST_PROGRAM>>,${bmpc_test_optimization},${bmpc_program_optimization}>")
# A binary for another computer (a robot's, docs/deployment.md): BMPC_NATIVE=OFF, and
# that computer's CPU in CMAKE_CXX_FLAGS (e.g. -mcpu=cortex-a78ae).
if(BMPC_NATIVE)
  target_compile_options(bmpc_build_options INTERFACE -march=native)
endif()

# Every target of this project, the MuJoCo tasks included: any error stops the program
# (no recovery), and assertions (Eigen's bounds and size checks) are on.
if(BMPC_SANITIZE)
  add_compile_options(-fsanitize=address,undefined -fno-sanitize-recover=all -fno-omit-frame-pointer -UNDEBUG -O1)
  add_link_options(-fsanitize=address,undefined)
endif()

# The kernel of the layers' inference products (include/bmpc/nn/gemm.hpp) in the programs
# built here: libxsmm's JIT small-matrix kernels where Debian's libxsmm-dev is found
# (auto), or Eigen's GEMM, the portable path. A consumer of the installed headers turns
# libxsmm on by defining BMPC_WITH_LIBXSMM and linking -lxsmm -lxsmmnoblas
# (docs/performance.md, "Kernels").
set(BMPC_KERNELS auto CACHE STRING "Products of the layers: auto (libxsmm if found), libxsmm or eigen")
set_property(CACHE BMPC_KERNELS PROPERTY STRINGS auto libxsmm eigen)
if(NOT BMPC_KERNELS MATCHES "^(auto|libxsmm|eigen)$")
  message(FATAL_ERROR "BMPC_KERNELS: unknown value '${BMPC_KERNELS}' (known: auto, libxsmm, eigen)")
endif()
set(bmpc_kernels eigen)
if(NOT BMPC_KERNELS STREQUAL "eigen")
  find_path(LIBXSMM_INCLUDE_DIR libxsmm.h)
  find_library(LIBXSMM_LIBRARY xsmm)
  find_library(LIBXSMM_NOBLAS_LIBRARY xsmmnoblas)
  if(LIBXSMM_INCLUDE_DIR AND LIBXSMM_LIBRARY AND LIBXSMM_NOBLAS_LIBRARY)
    set(bmpc_kernels libxsmm)
    find_package(Threads REQUIRED)
    # libxsmm before its BLAS stand-in, which satisfies libxsmm's references.
    target_include_directories(bmpc_build_options SYSTEM INTERFACE ${LIBXSMM_INCLUDE_DIR})
    target_link_libraries(bmpc_build_options INTERFACE ${LIBXSMM_LIBRARY} ${LIBXSMM_NOBLAS_LIBRARY}
      Threads::Threads ${CMAKE_DL_LIBS} m)
    target_compile_definitions(bmpc_build_options INTERFACE BMPC_WITH_LIBXSMM=1)
  elseif(BMPC_KERNELS STREQUAL "libxsmm")
    message(FATAL_ERROR "BMPC_KERNELS=libxsmm: libxsmm was not found (Debian: apt-get install ${bmpc_packages_kernels})")
  endif()
endif()
message(STATUS "bmpc: layer products with ${bmpc_kernels}")

# Gives every test added so far in the calling folder the ctest label `label`.
function(bmpc_label_folder_tests label)
  get_directory_property(folder_tests TESTS)
  if(folder_tests)
    set_tests_properties(${folder_tests} PROPERTIES LABELS ${label})
  endif()
endfunction()

# The optional parts find what they need beyond Eigen (cmake/packages.cmake) and are
# left out, with a message naming the Debian packages, when it is missing: a plain
# configure needs Eigen only (docs/getting-started.md). BMPC_REQUIRE_ALL (the scripts')
# makes a missing dependency of a part that is switched on an error instead.

# Training across processes (docs/distributed.md): bmpc/distributed/mpi.hpp and the
# programs' MPI mode, where MPI is found (Debian: libopenmpi-dev). Not in the sanitizer
# build: OpenMPI's own allocations would trip LeakSanitizer.
option(BMPC_MPI "Build the MPI parts where MPI is found" ON)
if(BMPC_MPI AND NOT BMPC_SANITIZE AND (BMPC_BUILD_TESTS OR BMPC_BUILD_EXAMPLES))
  bmpc_find_optional(mpi MPI COMPONENTS CXX)
  if(MPI_CXX_FOUND)
    add_library(bmpc_mpi INTERFACE)
    add_library(bmpc::mpi ALIAS bmpc_mpi)
    target_link_libraries(bmpc_mpi INTERFACE bmpc MPI::MPI_CXX)
    target_compile_definitions(bmpc_mpi INTERFACE BMPC_HAVE_MPI=1)
  endif()
endif()

# Examples first: the tests also cover the MuJoCo tasks the examples build.
if(BMPC_BUILD_TESTS OR BMPC_BUILD_FUZZERS)
  enable_testing()
endif()
if(BMPC_BUILD_EXAMPLES)
  add_subdirectory(examples)
endif()
if(BMPC_BUILD_TESTS)
  bmpc_find_optional(tests Catch2 2.13)
  bmpc_find_optional(tests nlohmann_json 3)
  if(Catch2_FOUND AND nlohmann_json_FOUND)
    add_subdirectory(tests)
  endif()
endif()
if(BMPC_BUILD_BENCHMARKS)
  bmpc_find_optional(benchmarks benchmark)
  if(benchmark_FOUND)
    add_subdirectory(benchmarks)
  endif()
endif()
if(BMPC_BUILD_FUZZERS)
  add_subdirectory(fuzz)
endif()
