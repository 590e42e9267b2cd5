#!/usr/bin/env bash
# Installs what is missing, builds everything in Release and runs the whole test suite.
source "$(dirname "${BASH_SOURCE[0]}")/common.sh"

bmpc_require_packages
# bmpc-train/bmpc-eval with the one agent their tests use (pendulum size, cpu preset).
bmpc_build -DBMPC_BUILD_TESTS=ON -DBMPC_BUILD_EXAMPLES=ON -DBMPC_BUILD_BENCHMARKS=ON \
  -DBMPC_DMC_PRESETS=cpu -DBMPC_DMC_SIZES=3x1
echo "== running the test suite"
cd "$BMPC_BUILD_DIR"
ctest --output-on-failure -j "$BMPC_JOBS" "$@"
