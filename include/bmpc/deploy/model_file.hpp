#pragma once
/// \file
/// \brief Exported models read back (docs/deployment.md): `load_model()` reads an
/// inference model and the settings it was trained with (a DeployConfig), from an
/// exported file or from a training checkpoint, for a planner that needs neither a
/// learner nor a replay buffer. Both files are written by the agent
/// (bmpc/agent/checkpoint.hpp: export_policy, save_checkpoint).

#include <filesystem>

#include "bmpc/deploy/config.hpp"
#include "bmpc/io/checkpoint.hpp"
#include "bmpc/io/config_text.hpp"
#include "bmpc/model/model.hpp"

namespace bmpc {

/// \brief An inference model read from a file, with the settings it was trained with
/// (its planner settings build a matching Mppi).
template <Dims D>
struct ModelFile {
  Model<D, float> model;  ///< the weights and their settings
  DeployConfig config;    ///< the model's and the planner's settings; config.planner for the planner
};

/// Reads the inference model of an exported file or of a training checkpoint. Throws
/// CheckpointError naming the file and the reason for a missing, corrupt or
/// mismatched file.
template <Dims D>
ModelFile<D> load_model(const io::CheckpointReader& in) {
  in.require_layout(D, sizeof(float));
  // The section is the agent's whole configuration: the learner's and the agent's own
  // settings are not read here.
  const auto config = io::read_config<DeployConfig>(in, "config.agent", io::UnknownKeys::skip);
  try {
    config.validate();
  } catch (const ConfigError& e) {
    in.fail(e.what());
  }
  ModelFile<D> file{Model<D, float>(config.model), config};
  io::check_state(in, file.model);
  io::read_state(in, file.model);
  return file;
}

/// Reads the inference model of the file at `path` (see the overload above).
template <Dims D>
ModelFile<D> load_model(const std::filesystem::path& path) {
  return load_model<D>(io::CheckpointReader(path));
}

}  // namespace bmpc
