#pragma once
/// \file
/// \brief Exported models (docs/deployment.md): `export_policy()` writes an inference
/// model and the configuration it was trained with; `load_model()` reads one back, from
/// an exported file or from a training checkpoint, for a planner that needs neither a
/// learner nor a replay buffer.

#include <filesystem>
#include <string>

#include "bmpc/agent/config.hpp"
#include "bmpc/io/checkpoint.hpp"
#include "bmpc/io/config_text.hpp"
#include "bmpc/model/model.hpp"

namespace bmpc {

/// Writes `model` and the configuration it was trained with (`config`) to `path`
/// atomically and durably. Throws NumericError when the weights are not finite.
template <Dims D>
void export_policy(const Model<D, float>& model, const AgentConfig& config, const std::filesystem::path& path) {
  if (!state::all_finite(model)) {
    throw NumericError("export_policy: the weights are not finite; " + path.string() + " is left as it was");
  }
  io::CheckpointWriter out(io::FileHeader::of(io::FileKind::model, D, sizeof(float)));
  out.add_text("config.agent", io::config_to_text(config));
  io::write_state(out, model);
  out.save(path);
}

/// The configuration a checkpoint or exported file records (section "config.agent");
/// throws CheckpointError when it is missing or malformed.
inline AgentConfig read_agent_config(const io::CheckpointReader& in) {
  AgentConfig config;
  try {
    io::config_from_text(in.section("config.agent"), config, "section 'config.agent'");
  } catch (const ConfigError& e) {
    in.fail(e.what());
  }
  return config;
}

/// \brief An inference model read from a file, with the configuration it was trained
/// with (its planner settings build a matching Mppi).
template <Dims D>
struct ModelFile {
  Model<D, float> model;  ///< the weights and their settings
  AgentConfig config;     ///< everything the file records; config.planner for the planner
};

/// Reads the inference model of an exported file or of a training checkpoint. Throws
/// CheckpointError naming the file and the reason for a missing, corrupt or
/// mismatched file.
template <Dims D>
ModelFile<D> load_model(const io::CheckpointReader& in) {
  in.require_layout(D, sizeof(float));
  AgentConfig config = read_agent_config(in);
  try {
    config.model.validate();
    config.planner.validate();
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
