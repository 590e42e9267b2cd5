#pragma once
/// \file
/// \brief The library version (kept equal to the CMake package version).

#define BMPC_VERSION_MAJOR 0
#define BMPC_VERSION_MINOR 1
#define BMPC_VERSION_PATCH 0

namespace bmpc {
inline constexpr int version_major = BMPC_VERSION_MAJOR;
inline constexpr int version_minor = BMPC_VERSION_MINOR;
inline constexpr int version_patch = BMPC_VERSION_PATCH;
}  // namespace bmpc
