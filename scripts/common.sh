# Shared by the scripts: installs the missing Debian packages of the parts a command
# needs (scripts/packages.txt) and configures and builds a Release tree. Source it; do
# not run it.
set -euo pipefail

BMPC_ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
BMPC_BUILD_DIR="${BMPC_BUILD_DIR:-$BMPC_ROOT/build/release}"
BMPC_JOBS="$(nproc)"
BMPC_ARCH="$(dpkg --print-architecture 2>/dev/null || uname -m)"
# BMPC_CONFIGURE_ONLY=1: install and configure, build and run nothing (scripts/fresh_root.sh).
BMPC_CONFIGURE_ONLY="${BMPC_CONFIGURE_ONLY:-0}"

# bmpc_read_part PART: BMPC_PART_ARCH (empty: every architecture) and BMPC_PART_LIST
# (its packages) from the part's line of scripts/packages.txt.
bmpc_read_part() {
  local line
  while IFS= read -r line; do
    if [[ "$line" =~ ^([a-z0-9-]+)( \[([a-z0-9]+)\])?:\ (.*)$ ]] && [ "${BASH_REMATCH[1]}" = "$1" ]; then
      BMPC_PART_ARCH="${BASH_REMATCH[3]}"
      read -r -a BMPC_PART_LIST <<< "${BASH_REMATCH[4]}"
      return
    fi
  done < "$BMPC_ROOT/scripts/packages.txt"
  echo "error: no part '$1' in scripts/packages.txt" >&2
  exit 2
}

# bmpc_has_part PART: whether the part exists on this architecture.
bmpc_has_part() {
  bmpc_read_part "$1"
  [ -z "$BMPC_PART_ARCH" ] || [ "$BMPC_PART_ARCH" = "$BMPC_ARCH" ]
}

# bmpc_part_packages PART...: BMPC_PART_PACKAGES becomes the packages of those parts that
# exist on this architecture.
bmpc_part_packages() {
  BMPC_PART_PACKAGES=()
  local part
  for part in "$@"; do
    if bmpc_has_part "$part"; then BMPC_PART_PACKAGES+=("${BMPC_PART_LIST[@]}"); fi
  done
}

# bmpc_require PART...: installs the parts' packages that are missing (as root), or
# prints the apt-get line that would.
bmpc_require() {
  bmpc_part_packages "$@"
  local missing=() pkg
  for pkg in $(printf '%s\n' "${BMPC_PART_PACKAGES[@]}" | sort -u); do
    if ! dpkg-query -W -f='${Status}' "$pkg" 2>/dev/null | grep -q "install ok installed"; then
      missing+=("$pkg")
    fi
  done
  if [ "${#missing[@]}" -eq 0 ]; then return 0; fi
  if [ "$(id -u)" -ne 0 ]; then
    echo "error: missing Debian packages (parts: $*). Install them as root with:" >&2
    echo "  apt-get install -y ${missing[*]}" >&2
    exit 1
  fi
  echo "== installing ${missing[*]}"
  local t0=$SECONDS
  export DEBIAN_FRONTEND=noninteractive
  apt-get update -qq
  apt-get install -y -qq --no-install-recommends "${missing[@]}"
  echo "== installed ${#missing[@]} packages in $((SECONDS - t0)) s"
}

# The parts and the configure options of bmpc-train and bmpc-eval (scripts/main.sh,
# scripts/sweep.sh): training on one machine needs neither MPI, nor rendering, nor tests.
BMPC_TRAIN_PARTS=(core examples mujoco plots kernels)
BMPC_TRAIN_OPTIONS=(-DBMPC_REQUIRE_ALL=ON -DBMPC_BUILD_TESTS=OFF -DBMPC_BUILD_EXAMPLES=ON -DBMPC_BUILD_BENCHMARKS=OFF
  -DBMPC_MPI=OFF -DBMPC_RENDER=OFF -DBMPC_DMC_SIZES="3x1;5x1;6x1;6x2;9x2;8x2;17x6;24x6;15x4;67x21")

# bmpc_build [cmake -D options...] [-- targets...]
bmpc_build() {
  local options=() targets=()
  while [ "$#" -gt 0 ] && [ "$1" != "--" ]; do options+=("$1"); shift; done
  if [ "$#" -gt 0 ]; then shift; targets=("$@"); fi
  echo "== configuring $BMPC_BUILD_DIR (Release)"
  cmake -S "$BMPC_ROOT" -B "$BMPC_BUILD_DIR" -DCMAKE_BUILD_TYPE=Release "${options[@]}" >/dev/null
  if [ "$BMPC_CONFIGURE_ONLY" = 1 ]; then return 0; fi
  echo "== building with $BMPC_JOBS jobs"
  local t0=$SECONDS
  if [ "${#targets[@]}" -gt 0 ]; then
    cmake --build "$BMPC_BUILD_DIR" -j "$BMPC_JOBS" --target "${targets[@]}"
  else
    cmake --build "$BMPC_BUILD_DIR" -j "$BMPC_JOBS"
  fi
  echo "== built $BMPC_BUILD_DIR in $((SECONDS - t0)) s"
}
