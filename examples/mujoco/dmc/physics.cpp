#include "dmc/physics.hpp"

#include <unistd.h>

#include <array>
#include <cstdlib>
#include <vector>

namespace dmc {

namespace {

std::filesystem::path executable_dir() {
  std::error_code ec;
  const auto exe = std::filesystem::read_symlink("/proc/self/exe", ec);
  return ec ? std::filesystem::path() : exe.parent_path();
}

}  // namespace

std::filesystem::path find_model(const std::string& file) {
  std::vector<std::filesystem::path> dirs;
  if (const char* env = std::getenv("BMPC_MUJOCO_MODELS"); env != nullptr && *env != '\0') dirs.emplace_back(env);
  if (const auto exe = executable_dir(); !exe.empty()) dirs.push_back(exe.parent_path() / "share" / "bmpc" / "mujoco");
  dirs.emplace_back(BMPC_MUJOCO_SOURCE_MODELS);
  std::string tried;
  for (const auto& dir : dirs) {
    const auto candidate = dir / file;
    if (std::filesystem::is_regular_file(candidate)) return candidate;
    tried += "\n  " + candidate.string();
  }
  throw ModelError("MuJoCo model '" + file + "' not found; looked for:" + tried +
                   "\n(set BMPC_MUJOCO_MODELS to the folder holding the models)");
}

Physics::Physics(const std::filesystem::path& path) : path_(path) {
  if (!std::filesystem::is_regular_file(path)) throw ModelError("MuJoCo model file not found: " + path.string());
  std::array<char, 1024> error{};
  model_.reset(mj_loadXML(path.c_str(), nullptr, error.data(), static_cast<int>(error.size())));
  if (!model_) throw ModelError("MuJoCo cannot compile " + path.string() + ": " + error.data());
  data_.reset(mj_makeData(model_.get()));
  if (!data_) throw ModelError("MuJoCo cannot allocate the data of " + path.string());
  reset();
}

void Physics::reset() {
  mj_resetData(model_.get(), data_.get());
  mj_forward(model_.get(), data_.get());
}

void Physics::forward() { mj_forward(model_.get(), data_.get()); }

void Physics::step(int n) {
  for (int i = 0; i < n; ++i) mj_step(model_.get(), data_.get());
  mj_step1(model_.get(), data_.get());
}

int Physics::id(mjtObj type, const char* name) const {
  const int i = mj_name2id(model_.get(), type, name);
  if (i < 0) throw ModelError(path_.string() + " has no " + mju_type2Str(type) + " named '" + name + "'");
  return i;
}

double Physics::total_mass() const { return mj_getTotalmass(model_.get()); }

}  // namespace dmc
