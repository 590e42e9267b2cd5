#pragma once
/// \file
/// \brief The library version (kept equal to the CMake package version).

/// Major version number.
#define BMPC_VERSION_MAJOR 0
/// Minor version number.
#define BMPC_VERSION_MINOR 1
/// Patch version number.
#define BMPC_VERSION_PATCH 0

namespace bmpc {
/// Major version number (BMPC_VERSION_MAJOR).
inline constexpr int version_major = BMPC_VERSION_MAJOR;
/// Minor version number (BMPC_VERSION_MINOR).
inline constexpr int version_minor = BMPC_VERSION_MINOR;
/// Patch version number (BMPC_VERSION_PATCH).
inline constexpr int version_patch = BMPC_VERSION_PATCH;
}  // namespace bmpc
