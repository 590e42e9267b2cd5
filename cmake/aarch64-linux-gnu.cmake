# Cross-compiling for 64-bit ARM Linux (a robot's Jetson or Raspberry Pi class computer)
# with Debian's g++-aarch64-linux-gnu, and running the results under qemu-user
# (qemu-user-static): `cmake -DCMAKE_TOOLCHAIN_FILE=cmake/aarch64-linux-gnu.cmake
# -DBMPC_NATIVE=OFF ...` (docs/deployment.md, "An ARM computer"). Eigen, Catch2 and
# nlohmann-json are headers: the host's packages serve the target too.
set(CMAKE_SYSTEM_NAME Linux)
set(CMAKE_SYSTEM_PROCESSOR aarch64)
set(CMAKE_C_COMPILER aarch64-linux-gnu-gcc)
set(CMAKE_CXX_COMPILER aarch64-linux-gnu-g++)
# Programs built for the target run through the emulator: ctest's tests and Catch2's
# test discovery at build time.
set(CMAKE_CROSSCOMPILING_EMULATOR qemu-aarch64-static -L /usr/aarch64-linux-gnu)
# Libraries come from the cross toolchain's root; header-only packages (their CMake
# files) from the host's.
set(CMAKE_FIND_ROOT_PATH /usr/aarch64-linux-gnu)
set(CMAKE_FIND_ROOT_PATH_MODE_PROGRAM NEVER)
set(CMAKE_FIND_ROOT_PATH_MODE_LIBRARY ONLY)
set(CMAKE_FIND_ROOT_PATH_MODE_INCLUDE BOTH)
set(CMAKE_FIND_ROOT_PATH_MODE_PACKAGE BOTH)
