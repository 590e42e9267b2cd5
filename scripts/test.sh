#!/usr/bin/env bash
# Installs what is missing, then builds and runs the whole test suite in stages:
#   fresh-root  the README's two commands install and configure in a minimal Debian 12
#               root that has nothing (scripts/fresh_root.sh, its fast form)
#   release     the library, examples and programs in Release (build/release), the layers'
#               products with libxsmm, and their tests
#   tooling     in the same tree: the benchmarks and the checks of the build itself (every
#               header on its own, compile-error cases, install and find_package, Doxygen,
#               valgrind on the MuJoCo tasks)
#   sanitize    the library's tests and the MuJoCo tasks' under AddressSanitizer +
#               UndefinedBehaviorSanitizer with Eigen's assertions on (build/sanitize),
#               the products with Eigen's kernel: CI tests both kernel paths
#   fuzz        the libFuzzer targets with clang, each fuzzing for 60 s (build/fuzz)
#   aarch64     the library's unit, golden and deployment tests cross-compiled for 64-bit
#               ARM and run under qemu, and a policy file written here acting the same
#               there (build/aarch64; on an x86-64 machine)
# BMPC_TEST_STAGES picks some (default: all); extra arguments go to the release ctest.
# BMPC_CONFIGURE_ONLY=1 installs and configures each stage's build and runs nothing.
source "$(dirname "${BASH_SOURCE[0]}")/common.sh"

stages="${BMPC_TEST_STAGES:-fresh-root release tooling sanitize fuzz aarch64}"
library_parts=(core examples mujoco plots kernels render video mpi tests tooling)
parts=()
for stage in $stages; do
  case "$stage" in
    fresh-root) parts+=(fresh-root) ;;
    release | sanitize) parts+=("${library_parts[@]}") ;;
    tooling) parts+=("${library_parts[@]}" benchmarks) ;;
    fuzz) parts+=(core examples fuzz) ;;
    aarch64) parts+=("${library_parts[@]}" aarch64) ;;  # the release tree writes the policy file
    *) echo "error: unknown stage '$stage' in BMPC_TEST_STAGES (known: fresh-root release tooling sanitize fuzz aarch64)" >&2
       exit 2 ;;
  esac
done
bmpc_require "${parts[@]}"

# The layers' products with libxsmm where the architecture has it, otherwise Eigen's.
kernels=eigen
if bmpc_has_part kernels; then kernels=libxsmm; fi
# bmpc-train/bmpc-eval with the one agent their tests use (pendulum size, cpu preset).
release=(-DBMPC_REQUIRE_ALL=ON -DBMPC_BUILD_TESTS=ON -DBMPC_BUILD_EXAMPLES=ON -DBMPC_KERNELS=$kernels
  -DBMPC_DMC_PRESETS=cpu -DBMPC_DMC_SIZES=3x1 "-DBMPC_DMC_RECIPES=bmpc;tdmpc2")

run_stage() {
  if [ "$BMPC_CONFIGURE_ONLY" = 1 ]; then return 0; fi
  echo "== running the $1 tests"
  local t0=$SECONDS
  (cd "$BMPC_BUILD_DIR" && ctest --output-on-failure -j "$BMPC_JOBS" "${@:2}")
  echo "== ran the $1 tests in $((SECONDS - t0)) s"
}

for stage in $stages; do
  case "$stage" in
    fresh-root)
      if [ "$BMPC_CONFIGURE_ONLY" = 1 ]; then continue; fi  # not inside a fresh root of its own
      echo "== the README's commands in a fresh Debian 12 root (install and configure)"
      bash "$BMPC_ROOT/scripts/fresh_root.sh" --configure ;;
    release)
      BMPC_BUILD_DIR="$BMPC_ROOT/build/release"
      bmpc_build "${release[@]}" -DBMPC_BUILD_BENCHMARKS=OFF
      run_stage release -LE tooling "$@" ;;
    tooling)
      BMPC_BUILD_DIR="$BMPC_ROOT/build/release"
      bmpc_build "${release[@]}" -DBMPC_BUILD_BENCHMARKS=ON -- all bmpc_header_check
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
    aarch64)
      if ! bmpc_has_part aarch64; then echo "== no aarch64 stage on $BMPC_ARCH (the suite runs natively here)"; continue; fi
      # The host's deploy_tests writes the policy and checkpoint files that the aarch64
      # build must load and act on as the host does.
      BMPC_BUILD_DIR="$BMPC_ROOT/build/release"
      bmpc_build "${release[@]}" -- deploy_tests
      BMPC_BUILD_DIR="$BMPC_ROOT/build/aarch64"
      aarch64_tests=(math_tests nn_tests model_tests planning_tests deploy_tests allocation_tests)
      bmpc_build -DCMAKE_TOOLCHAIN_FILE="$BMPC_ROOT/cmake/aarch64-linux-gnu.cmake" -DBMPC_NATIVE=OFF \
        -DBMPC_REQUIRE_ALL=ON -DBMPC_BUILD_TESTS=ON -DBMPC_BUILD_EXAMPLES=OFF -DBMPC_BUILD_BENCHMARKS=OFF \
        -DBMPC_MPI=OFF -DBMPC_INSTALL=OFF -DBMPC_KERNELS=eigen \
        -DBMPC_HOST_DEPLOY_TESTS="$BMPC_ROOT/build/release/tests/deploy_tests" -- "${aarch64_tests[@]}"
      run_stage aarch64 -R "^($(IFS='|'; echo "${aarch64_tests[*]}"))\$|^portable files" ;;
  esac
done
