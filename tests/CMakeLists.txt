include(Catch)
# Every program here builds at the tests' optimisation level (the top-level CMakeLists.txt).
set_property(DIRECTORY PROPERTY BMPC_TEST_PROGRAM ON)

# Warnings for our own code; Eigen and Catch2 come in as system headers.
add_library(bmpc_test_options INTERFACE)
target_compile_options(bmpc_test_options INTERFACE -Wall -Wextra -Wpedantic)
target_link_libraries(bmpc_test_options INTERFACE bmpc::bmpc bmpc_build_options Catch2::Catch2)
target_include_directories(bmpc_test_options INTERFACE ${CMAKE_CURRENT_SOURCE_DIR})
if(BMPC_SANITIZE)
  target_compile_definitions(bmpc_test_options INTERFACE BMPC_TEST_UNDER_SANITIZERS=1)
endif()
if(CMAKE_CROSSCOMPILING)
  target_compile_definitions(bmpc_test_options INTERFACE BMPC_TEST_UNDER_EMULATOR=1)
endif()

add_library(bmpc_test_main OBJECT support/catch_main.cpp)
target_link_libraries(bmpc_test_main PRIVATE Catch2::Catch2)
# Catch2's runner is not under test and not hot: unoptimised and uninstrumented, it
# compiles in a fraction of the time (the sanitizers still check the tests' code).
target_compile_options(bmpc_test_main PRIVATE -O0 $<$<BOOL:${BMPC_SANITIZE}>:-fno-sanitize=all>)

# ctest labels: `unit`, `reliability`, `mujoco`, `example`, `tooling` (checks of the
# build) say what a test covers; `slow` is added to the test cases tagged [learning],
# [slow] or [kill] (learning runs, long reruns, processes killed from outside), so
# `ctest -L unit -LE slow` runs the quick unit tests (seconds each).
# The sanitizer build runs the library's checks, not its long training runs: it leaves
# out the slow cases (minutes each under the sanitizers; their code paths run in the
# other cases there).
set(bmpc_slow_spec "[learning],[slow],[kill]")

# One executable per folder of tests; every Catch2 test case becomes a ctest test,
# labelled `label` (and also `slow` for the slow cases), but the hidden ones ([.name]:
# run by a test that names them).
# Each executable compiles as one unity file: its sources mostly instantiate the same
# agents, which then compile once instead of once per file (an agent is most of a test
# file's compile time; docs/performance.md, "Build time").
# Cross-compiled (scripts/test.sh's aarch64 stage), each executable is one ctest test
# of its quick cases: under the emulator a process start costs seconds, and a fixture
# shared by a file's cases (a trained agent) minutes.
function(bmpc_add_test name label)
  add_executable(${name} ${ARGN} $<TARGET_OBJECTS:bmpc_test_main>)
  set_target_properties(${name} PROPERTIES UNITY_BUILD ON UNITY_BUILD_BATCH_SIZE 0)
  target_link_libraries(${name} PRIVATE bmpc_test_options)
  if(CMAKE_CROSSCOMPILING)
    add_test(NAME ${name} COMMAND ${name} "~[.]~[learning]~[slow]~[kill]")
    set_tests_properties(${name} PROPERTIES LABELS ${label})
    return()
  endif()
  catch_discover_tests(${name} TEST_PREFIX "${name}: " TEST_SPEC "~[.]~[learning]~[slow]~[kill]"
    PROPERTIES LABELS ${label})
  if(NOT BMPC_SANITIZE)
    # Both labels on the slow cases: catch_discover_tests splits a list given in
    # PROPERTIES, so they are set on its list of discovered tests, in a file that ctest
    # reads after the discovery's.
    catch_discover_tests(${name} TEST_PREFIX "${name}: " TEST_SPEC "${bmpc_slow_spec}"
      TEST_LIST ${name}_slow_tests)
    set(labels_file ${CMAKE_CURRENT_BINARY_DIR}/${name}_slow_labels.cmake)
    file(WRITE ${labels_file} "if(${name}_slow_tests)\n"
      "  set_tests_properties(\${${name}_slow_tests} PROPERTIES LABELS \"slow;${label}\")\n"
      "endif()\n")
    set_property(DIRECTORY APPEND PROPERTY TEST_INCLUDE_FILES ${labels_file})
  endif()
endfunction()

bmpc_add_test(math_tests unit
  math/gaussian_test.cpp
  math/random_test.cpp
  math/running_scale_test.cpp
  math/statistics_test.cpp
  math/two_hot_test.cpp)
bmpc_add_test(nn_tests unit
  nn/bf16_test.cpp
  nn/gemm_test.cpp
  nn/gradient_test.cpp
  nn/init_test.cpp
  nn/layers_test.cpp
  nn/mlp_test.cpp
  nn/optim_test.cpp)
find_package(Threads REQUIRED)
bmpc_add_test(model_tests unit model/golden_test.cpp model/tdmpc2_golden_test.cpp model/learner_test.cpp
  model/recipes_test.cpp distributed/sharded_update_test.cpp)
target_link_libraries(model_tests PRIVATE nlohmann_json::nlohmann_json Threads::Threads)
target_compile_definitions(model_tests PRIVATE
  BMPC_GOLDEN_FILE="${CMAKE_CURRENT_SOURCE_DIR}/data/bmpc_tiny.json"
  BMPC_TDMPC2_GOLDEN_FILE="${CMAKE_CURRENT_SOURCE_DIR}/data/tdmpc2_tiny.json")

target_link_libraries(nn_tests PRIVATE Threads::Threads)
if(bmpc_kernels STREQUAL "libxsmm")
  target_compile_definitions(nn_tests PRIVATE BMPC_EXPECT_LIBXSMM=1)
endif()
# The AVX512-BF16 kernel's test: skipped, not passed, on a CPU without the instruction.
add_test(NAME "nn_tests: the AVX512-BF16 kernel agrees with the emulated bf16 product"
         COMMAND nn_tests "the AVX512-BF16 kernel agrees with the emulated bf16 product")
set_tests_properties("nn_tests: the AVX512-BF16 kernel agrees with the emulated bf16 product" PROPERTIES
                     LABELS unit SKIP_REGULAR_EXPRESSION "SKIPPED: this CPU has no AVX512-BF16")

# Checks of the build and the tooling rather than of run-time behaviour; the sanitizer
# build (BMPC_SANITIZE) leaves them out, and the allocation test, which replaces the
# allocator that AddressSanitizer needs, and valgrind, which cannot run beside it.
set(bmpc_tooling_checks ON)
if(BMPC_SANITIZE)
  set(bmpc_tooling_checks OFF)
endif()

if(bmpc_tooling_checks)
# Every public header compiles on its own (it includes what it uses).
file(GLOB_RECURSE bmpc_public_headers RELATIVE ${PROJECT_SOURCE_DIR}/include
  CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/include/bmpc/*.hpp)
set(header_check_sources)
foreach(header IN LISTS bmpc_public_headers)
  string(MAKE_C_IDENTIFIER ${header} stem)
  set(tu ${CMAKE_CURRENT_BINARY_DIR}/header_check/${stem}.cpp)
  file(CONFIGURE OUTPUT ${tu} CONTENT "#include \"${header}\"\n#include \"${header}\"\n")
  list(APPEND header_check_sources ${tu})
endforeach()
# mpi.hpp needs MPI: checked where it is found.
if(NOT TARGET bmpc_mpi)
  list(FILTER header_check_sources EXCLUDE REGEX "bmpc_distributed_mpi_hpp")
endif()
# Built on request (scripts/test.sh's tooling stage): `--target bmpc_header_check`.
add_library(bmpc_header_check OBJECT EXCLUDE_FROM_ALL ${header_check_sources})
target_link_libraries(bmpc_header_check PRIVATE bmpc_test_options)
if(TARGET bmpc_mpi)
  target_link_libraries(bmpc_header_check PRIVATE bmpc_mpi)
endif()

# The folders of include/bmpc include each other only as docs/design.md's table allows
# ("The structure"); the check reads the table and every header's includes.
add_test(NAME "layering: every include is one that docs/design.md allows"
  COMMAND ${CMAKE_COMMAND} -DSOURCE_DIR=${PROJECT_SOURCE_DIR} -P ${CMAKE_CURRENT_SOURCE_DIR}/layering/check.cmake)
set_tests_properties("layering: every include is one that docs/design.md allows" PROPERTIES LABELS tooling)

# Compile-error tests: each failing case must fail with the stated message, and its
# twin (the same file without BMPC_COMPILE_FAIL) must compile.
set(compile_includes "${PROJECT_SOURCE_DIR}/include|$<JOIN:$<TARGET_PROPERTY:Eigen3::Eigen,INTERFACE_INCLUDE_DIRECTORIES>,|>")
# Extra arguments are compiler definitions of the failing case (e.g. which member to drop).
function(bmpc_add_compile_test name source regex)
  foreach(mode fail pass)
    add_test(NAME "compile_${mode}: ${name}"
      COMMAND ${CMAKE_COMMAND}
        -DCXX=${CMAKE_CXX_COMPILER}
        -DINCLUDES=${compile_includes}
        -DSOURCE=${CMAKE_CURRENT_SOURCE_DIR}/compile_fail/${source}
        -DEXPECT=${mode}
        -DREGEX=${regex}
        -DDEFINES=${ARGN}
        -P ${CMAKE_CURRENT_SOURCE_DIR}/compile_fail/check.cmake)
    set_tests_properties("compile_${mode}: ${name}" PROPERTIES LABELS tooling)
  endforeach()
endfunction()
bmpc_add_compile_test(mlp_widths_must_chain mlp_widths.cpp
  "consecutive layers do not chain: a layer's out_dim must equal the next layer's in_dim")
bmpc_add_compile_test(simnorm_width_must_divide simnorm_width.cpp
  "the layer width must be a multiple of the SimNorm group size")
bmpc_add_compile_test(trainer_sizes_must_match trainer_env_sizes.cpp
  "the environment's obs_dim differs from the agent's Dims::obs")
bmpc_add_compile_test(trainer_needs_an_environment trainer_not_environment.cpp
  "the environment type needs `StepResult<obs_dim> step(const ActionVector<action_dim>&)`")
bmpc_add_compile_test(planning_model_needs_a_discount planning_model_members.cpp
  "a planning model needs `double discount() const`" BMPC_MISSING=1)
bmpc_add_compile_test(planning_model_needs_next planning_model_members.cpp
  "a planning model needs `void next(ConstRef<latent_dim> z, ConstRef<action_dim> a, Ref<latent_dim> z_next, Workspace&) const`"
  BMPC_MISSING=2)
bmpc_add_compile_test(planning_model_needs_a_terminal_value planning_model_members.cpp
  "a planning model needs a terminal value" BMPC_MISSING=3)

# The installed package works for a consumer that uses find_package(bmpc).
add_test(NAME "package: install and find_package"
  COMMAND ${CMAKE_COMMAND}
    -DBUILD_DIR=${PROJECT_BINARY_DIR}
    -DCONSUMER_DIR=${CMAKE_CURRENT_SOURCE_DIR}/package/consumer
    -DWORK_DIR=${CMAKE_CURRENT_BINARY_DIR}/package_test
    -DCXX=${CMAKE_CXX_COMPILER}
    -DGENERATOR=${CMAKE_GENERATOR}
    -DVERSION=${PROJECT_VERSION}
    -P ${CMAKE_CURRENT_SOURCE_DIR}/package/run.cmake)
set_tests_properties("package: install and find_package" PROPERTIES LABELS tooling)

# The API reference builds without a single Doxygen warning.
bmpc_find_program(tooling DOXYGEN doxygen)
if(DOXYGEN)
  add_test(NAME "docs: doxygen without warnings"
    COMMAND ${CMAKE_COMMAND} -DDOXYGEN=${DOXYGEN} -DSOURCE_DIR=${PROJECT_SOURCE_DIR}
      -DOUTPUT=${CMAKE_CURRENT_BINARY_DIR}/doxygen -P ${CMAKE_CURRENT_SOURCE_DIR}/doxygen/check.cmake)
  set_tests_properties("docs: doxygen without warnings" PROPERTIES LABELS tooling)
endif()

# Every C++ block of the README and docs/ compiles (syntax only, which instantiates
# the templates) with the includes its page shows; tests/snippets/check.py says how a
# fragment names its wrapper. Some pages use the MuJoCo tasks: checked where they build.
bmpc_find_program(tooling PYTHON3 python3)
if(PYTHON3 AND TARGET bmpc_dmc)
  find_package(mujoco CONFIG REQUIRED)  # its target, imported in examples/ only
  set(snippet_includes "${compile_includes}|${PROJECT_SOURCE_DIR}/examples/mujoco|$<JOIN:$<TARGET_PROPERTY:mujoco::mujoco,INTERFACE_INCLUDE_DIRECTORIES>,|>")
  add_test(NAME "docs: every C++ block compiles"
    COMMAND ${PYTHON3} ${CMAKE_CURRENT_SOURCE_DIR}/snippets/check.py ${PROJECT_SOURCE_DIR}
      --cxx ${CMAKE_CXX_COMPILER} --includes ${snippet_includes} --jobs 2 --out ${CMAKE_CURRENT_BINARY_DIR}/snippets)
  set_tests_properties("docs: every C++ block compiles" PROPERTIES LABELS tooling PROCESSORS 2
    PASS_REGULAR_EXPRESSION "all [0-9]+ units compile")
endif()

# Its own executable: it replaces the global allocation functions to count them.
# Learners across MPI processes (docs/distributed.md), where MPI is found: 2 ranks, and
# 3 (slices of unequal use) on this 2-core machine's oversubscribed cores.
if(TARGET bmpc_mpi)
  add_executable(bmpc_mpi_test distributed/mpi_test.cpp)
  target_link_libraries(bmpc_mpi_test PRIVATE bmpc_mpi bmpc_test_options)
  foreach(ranks 2 3)
    add_test(NAME "mpi: ${ranks} ranks share a batch and agree to the bit" COMMAND ${MPIEXEC_EXECUTABLE}
      ${MPIEXEC_NUMPROC_FLAG} ${ranks} --oversubscribe ${MPIEXEC_PREFLAGS} $<TARGET_FILE:bmpc_mpi_test>)
    set_tests_properties("mpi: ${ranks} ranks share a batch and agree to the bit" PROPERTIES LABELS "unit;mpi"
      PASS_REGULAR_EXPRESSION "${ranks} ranks: PASS" PROCESSORS ${ranks}
      ENVIRONMENT "OMPI_ALLOW_RUN_AS_ROOT=1;OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1;OMPI_MCA_rmaps_base_oversubscribe=1")
  endforeach()
endif()

bmpc_add_test(allocation_tests unit planning/no_allocation_test.cpp)
target_link_libraries(allocation_tests PRIVATE Threads::Threads)
endif()

bmpc_add_test(planning_tests unit planning/mppi_test.cpp)
target_link_libraries(planning_tests PRIVATE Threads::Threads)

bmpc_add_test(env_tests unit env/environment_test.cpp buffer/replay_buffer_test.cpp)
bmpc_add_test(agent_tests unit agent/agent_test.cpp agent/trainer_test.cpp io/config_text_test.cpp
  agent/recipes_agent_test.cpp agent/episodic_test.cpp agent/online_test.cpp)
bmpc_add_test(deploy_tests unit deploy/deploy_test.cpp)
target_link_libraries(deploy_tests PRIVATE Threads::Threads)
# Cross-compiled (scripts/test.sh's aarch64 stage): the files that the host's own
# deploy_tests writes load here, and act as on the host.
set(BMPC_HOST_DEPLOY_TESTS "" CACHE FILEPATH "The host build's deploy_tests, when cross-compiling")
if(CMAKE_CROSSCOMPILING AND BMPC_HOST_DEPLOY_TESTS)
  set(portable_dir ${CMAKE_CURRENT_BINARY_DIR}/portable_files)
  string(REPLACE ";" " " emulator "${CMAKE_CROSSCOMPILING_EMULATOR}")
  add_test(NAME "portable files: a policy file and a checkpoint from the host act the same here" COMMAND bash -c
    "rm -rf ${portable_dir} && export BMPC_PORTABLE_DIR=${portable_dir} && ${BMPC_HOST_DEPLOY_TESTS} '[.portable-write]' && ${emulator} $<TARGET_FILE:deploy_tests> -s '[.portable-check]'")
  set_tests_properties("portable files: a policy file and a checkpoint from the host act the same here" PROPERTIES
    LABELS unit PASS_REGULAR_EXPRESSION "largest difference from the host's numbers: .*All tests passed")
endif()
target_link_libraries(agent_tests PRIVATE Threads::Threads)
# The online hand-over (the queue, the weight exchange, the actor and learner threads)
# under ThreadSanitizer: the [threads] cases of online_test.cpp, in a build of their own
# flags (it cannot share AddressSanitizer's build).
include(CheckCXXSourceCompiles)
set(CMAKE_REQUIRED_FLAGS -fsanitize=thread)
set(CMAKE_REQUIRED_LINK_OPTIONS -fsanitize=thread)
check_cxx_source_compiles("int main() { return 0; }" BMPC_HAVE_TSAN)
unset(CMAKE_REQUIRED_FLAGS)
unset(CMAKE_REQUIRED_LINK_OPTIONS)
if(BMPC_HAVE_TSAN AND NOT BMPC_SANITIZE AND NOT CMAKE_CROSSCOMPILING)
  add_executable(online_tsan_tests agent/online_test.cpp $<TARGET_OBJECTS:bmpc_test_main>)
  target_link_libraries(online_tsan_tests PRIVATE bmpc_test_options Threads::Threads)
  target_compile_definitions(online_tsan_tests PRIVATE BMPC_TEST_UNDER_SANITIZERS=1)
  target_compile_options(online_tsan_tests PRIVATE -fsanitize=thread -O1 -g)
  target_link_options(online_tsan_tests PRIVATE -fsanitize=thread)
  catch_discover_tests(online_tsan_tests TEST_PREFIX "online_tsan_tests: " TEST_SPEC "[threads]"
    PROPERTIES LABELS unit ENVIRONMENT "TSAN_OPTIONS=halt_on_error=1")
endif()
# Learning runs only: none of them runs in the sanitizer build.
if(NOT BMPC_SANITIZE)
  bmpc_add_test(end_to_end_tests unit agent/end_to_end_test.cpp)
  target_link_libraries(end_to_end_tests PRIVATE Threads::Threads)
endif()

# The MuJoCo tasks of the examples (no agent inside: cheap to build).
if(TARGET bmpc_dmc)
  bmpc_add_test(mujoco_tests mujoco mujoco/tolerance_test.cpp mujoco/tasks_test.cpp mujoco/humanoid_test.cpp)
  target_link_libraries(mujoco_tests PRIVATE bmpc_dmc)
  # Headless rendering, PNG and video (examples/mujoco/render/), where it is built.
  if(TARGET bmpc_dmc_render)
    bmpc_add_test(mujoco_render_tests mujoco mujoco/render_test.cpp)
    target_link_libraries(mujoco_render_tests PRIVATE bmpc_dmc_render)
  endif()
  # The model and data of every task are freed: no leak, no invalid access. valgrind
  # cannot run AVX-512 code, so this build of the task tests is portable.
  if(bmpc_tooling_checks)
    bmpc_find_program(tooling VALGRIND valgrind)
  endif()
  if(VALGRIND AND bmpc_tooling_checks)
    add_executable(mujoco_memory_tests mujoco/tasks_test.cpp $<TARGET_OBJECTS:bmpc_test_main>)
    target_link_libraries(mujoco_memory_tests PRIVATE bmpc_dmc Catch2::Catch2)
    add_test(NAME "mujoco_tests under valgrind: no leaks"
      COMMAND ${VALGRIND} --leak-check=full --errors-for-leak-kinds=definite,indirect --error-exitcode=1
        $<TARGET_FILE:mujoco_memory_tests> "[memory]")
    set_tests_properties("mujoco_tests under valgrind: no leaks" PROPERTIES LABELS "mujoco;tooling")
  endif()
endif()

# Reliability: identical reruns, faults recovered from or reported (non-finite values,
# a full disk, inconsistent checkpoints) and training processes killed with SIGKILL
# (not in the sanitizer build, with the long run: see bmpc_test_spec).
if(BMPC_SANITIZE)
  bmpc_add_test(reliability_tests reliability reliability/determinism_test.cpp reliability/faults_test.cpp)
  target_link_libraries(reliability_tests PRIVATE Threads::Threads)
  return()
endif()
add_executable(bmpc_training_process reliability/training_process.cpp)
target_link_libraries(bmpc_training_process PRIVATE bmpc_test_options Threads::Threads)
bmpc_add_test(reliability_tests reliability
  reliability/determinism_test.cpp
  reliability/faults_test.cpp
  reliability/kill_test.cpp)
target_link_libraries(reliability_tests PRIVATE Threads::Threads)
target_compile_definitions(reliability_tests PRIVATE BMPC_TRAINING_PROCESS="$<TARGET_FILE:bmpc_training_process>")
add_dependencies(reliability_tests bmpc_training_process)

# The long run (docs/reliability.md): a buffer filled many times over with reanalysis,
# memory flat. The suite runs a short version; the documented command runs it long.
add_executable(bmpc_long_run reliability/long_run.cpp)
target_link_libraries(bmpc_long_run PRIVATE bmpc_test_options Threads::Threads)
add_test(NAME "long run: buffer filled 3 times, invariants hold, memory flat"
  COMMAND bmpc_long_run --laps 3 --capacity 1000 --max-growth-kib 1024)
set_tests_properties("long run: buffer filled 3 times, invariants hold, memory flat" PROPERTIES
  LABELS "reliability;slow")
