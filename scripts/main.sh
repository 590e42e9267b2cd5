#!/usr/bin/env bash
# Installs what is missing, builds in Release and runs the main example.
source "$(dirname "${BASH_SOURCE[0]}")/common.sh"

bmpc_require_packages
bmpc_build -DBMPC_BUILD_TESTS=OFF -DBMPC_BUILD_EXAMPLES=ON -DBMPC_BUILD_BENCHMARKS=OFF \
  -- bmpc_point_mass
echo "== training a BMPC agent on the point-mass task"
"$BMPC_BUILD_DIR/examples/bmpc_point_mass" --out "$BMPC_ROOT/out/point_mass" "$@"
