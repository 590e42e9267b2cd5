#pragma once
// Helpers the reliability tests share, around the small point-mass agent.

#include <filesystem>
#include <fstream>
#include <iterator>
#include <string>
#include <unistd.h>

#include "bmpc/agent.hpp"
#include "bmpc/env/point_mass.hpp"
#include "support/light_agent.hpp"

namespace reliability {

inline constexpr bmpc::Dims kDims = bmpc::test::kLightDims;
using bmpc::test::light_config;

using bmpc::test::quiet_run;

inline std::filesystem::path temp_dir(const std::string& name) {
  const auto dir = std::filesystem::temp_directory_path() / ("bmpc_" + name + "_" + std::to_string(::getpid()));
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir);
  return dir;
}

inline std::string read_text(const std::filesystem::path& path) {
  std::ifstream in(path, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

}  // namespace reliability
