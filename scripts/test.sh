#!/usr/bin/env bash
# Installs what is missing, then builds and runs the whole test suite in three builds:
#   release   the library, examples and programs in Release (build/release), the layers'
#             products with libxsmm, and their tests
#   tooling   in the same tree: the benchmarks and the checks of the build itself (every
#             header on its own, compile-error cases, install and find_package, Doxygen,
#             valgrind on the MuJoCo tasks)
#   sanitize  the library's tests and the MuJoCo tasks' under AddressSanitizer +
#             UndefinedBehaviorSanitizer with Eigen's assertions on (build/sanitize),
#             the products with Eigen's kernel: CI tests both kernel paths
#   fuzz      the libFuzzer targets with clang, each fuzzing for 60 s (build/fuzz)
# BMPC_TEST_STAGES picks some (default: all four); extra arguments go to the release ctest.
source "$(dirname "${BASH_SOURCE[0]}")/common.sh"

stages="${BMPC_TEST_STAGES:-release tooling sanitize fuzz}"
# ffmpeg (and its ffprobe) for the video tests; OpenMPI for the tests across processes.
case " $stages " in
  *" fuzz "*) bmpc_require_packages ffmpeg libopenmpi-dev openmpi-bin clang-14 libclang-rt-14-dev ;;  # libFuzzer
  *) bmpc_require_packages ffmpeg libopenmpi-dev openmpi-bin ;;
esac
# bmpc-train/bmpc-eval with the one agent their tests use (pendulum size, cpu preset).
dmc=(-DBMPC_DMC_PRESETS=cpu -DBMPC_DMC_SIZES=3x1 "-DBMPC_DMC_RECIPES=bmpc;tdmpc2")

run_stage() {
  echo "== running the $1 tests"
  (cd "$BMPC_BUILD_DIR" && ctest --output-on-failure -j "$BMPC_JOBS" "${@:2}")
}

for stage in $stages; do
  case "$stage" in
    release)
      BMPC_BUILD_DIR="$BMPC_ROOT/build/release"
      bmpc_build -DBMPC_REQUIRE_ALL=ON -DBMPC_BUILD_TESTS=ON -DBMPC_BUILD_EXAMPLES=ON -DBMPC_BUILD_BENCHMARKS=OFF \
        -DBMPC_KERNELS=libxsmm "${dmc[@]}"
      run_stage release -LE tooling "$@" ;;
    tooling)
      BMPC_BUILD_DIR="$BMPC_ROOT/build/release"
      bmpc_build -DBMPC_REQUIRE_ALL=ON -DBMPC_BUILD_TESTS=ON -DBMPC_BUILD_EXAMPLES=ON -DBMPC_BUILD_BENCHMARKS=ON \
        -DBMPC_KERNELS=libxsmm "${dmc[@]}" -- all bmpc_header_check
      run_stage tooling -L tooling ;;
    sanitize)
      BMPC_BUILD_DIR="$BMPC_ROOT/build/sanitize"
      # The MuJoCo tasks without agents: bmpc-train's runs use the full planner of docs/algorithm.md,
      # too slow under the sanitizers (their library code is tested there on its own).
      bmpc_build -DBMPC_REQUIRE_ALL=ON -DBMPC_SANITIZE=ON -DBMPC_BUILD_TESTS=ON -DBMPC_BUILD_EXAMPLES=ON -DBMPC_BUILD_BENCHMARKS=OFF \
        -DBMPC_INSTALL=OFF -DBMPC_KERNELS=eigen -DBMPC_DMC_PRESETS=cpu -DBMPC_DMC_SIZES=""
      run_stage sanitize ;;
    fuzz)
      BMPC_BUILD_DIR="$BMPC_ROOT/build/fuzz"
      bmpc_build -DBMPC_REQUIRE_ALL=ON -DCMAKE_CXX_COMPILER=clang++-14 -DBMPC_BUILD_FUZZERS=ON -DBMPC_BUILD_TESTS=OFF \
        -DBMPC_BUILD_EXAMPLES=OFF -DBMPC_BUILD_BENCHMARKS=OFF -DBMPC_INSTALL=OFF
      # The fuzzers side by side, one core each, after the seed corpus is written.
      run_stage fuzz ;;
    *) echo "error: unknown stage '$stage' in BMPC_TEST_STAGES (known: release tooling sanitize fuzz)" >&2; exit 2 ;;
  esac
done
