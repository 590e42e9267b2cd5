# Shared by scripts/main.sh and scripts/test.sh: installs missing Debian packages and
# configures and builds a Release tree. Source it; do not run it.
set -euo pipefail

BMPC_ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
BMPC_BUILD_DIR="${BMPC_BUILD_DIR:-$BMPC_ROOT/build/release}"
BMPC_JOBS="$(nproc)"

# The Debian 12 packages every build needs.
# libqhull-dev only because Debian's mujoco CMake package names its include folder.
# Headless rendering of the MuJoCo tasks (docs/video.md): EGL and OpenGL's headers and
# libraries (CMake's FindOpenGL with EGL also wants libOpenGL.so, from libopengl-dev),
# Mesa's EGL and its software rasteriser, zlib for PNG.
BMPC_PACKAGES=(cmake g++ make libeigen3-dev catch2 libbenchmark-dev nlohmann-json3-dev doxygen
  libmujoco-dev libqhull-dev libcli11-dev python3-matplotlib valgrind libxsmm-dev
  libegl-dev libgl-dev libopengl-dev libegl-mesa0 libgl1-mesa-dri zlib1g-dev)

bmpc_require_packages() {
  local missing=()
  local pkg
  for pkg in "${BMPC_PACKAGES[@]}" "$@"; do
    if ! dpkg-query -W -f='${Status}' "$pkg" 2>/dev/null | grep -q "install ok installed"; then
      missing+=("$pkg")
    fi
  done
  if [ "${#missing[@]}" -eq 0 ]; then return 0; fi
  if [ "$(id -u)" -ne 0 ]; then
    echo "error: missing Debian packages. Install them as root with:" >&2
    echo "  apt-get install -y ${missing[*]}" >&2
    exit 1
  fi
  echo "== installing ${missing[*]}"
  export DEBIAN_FRONTEND=noninteractive
  apt-get update -qq
  apt-get install -y -qq --no-install-recommends "${missing[@]}"
}

# bmpc_build [cmake -D options...] [-- targets...]
bmpc_build() {
  local options=() targets=()
  while [ "$#" -gt 0 ] && [ "$1" != "--" ]; do options+=("$1"); shift; done
  if [ "$#" -gt 0 ]; then shift; targets=("$@"); fi
  echo "== configuring $BMPC_BUILD_DIR (Release)"
  cmake -S "$BMPC_ROOT" -B "$BMPC_BUILD_DIR" -DCMAKE_BUILD_TYPE=Release "${options[@]}" >/dev/null
  echo "== building with $BMPC_JOBS jobs"
  if [ "${#targets[@]}" -gt 0 ]; then
    cmake --build "$BMPC_BUILD_DIR" -j "$BMPC_JOBS" --target "${targets[@]}"
  else
    cmake --build "$BMPC_BUILD_DIR" -j "$BMPC_JOBS"
  fi
}
