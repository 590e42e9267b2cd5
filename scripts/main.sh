#!/usr/bin/env bash
# Installs what is missing, builds in Release and runs the main example.
source "$(dirname "${BASH_SOURCE[0]}")/common.sh"

bmpc_require_packages
bmpc_build -DBMPC_BUILD_TESTS=OFF -DBMPC_BUILD_EXAMPLES=ON -DBMPC_BUILD_BENCHMARKS=OFF \
  -- bmpc_fit_function
echo "== fitting a network with the bmpc building blocks"
"$BMPC_BUILD_DIR/examples/bmpc_fit_function" "$@"
