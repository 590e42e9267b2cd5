#pragma once
/// \file
/// \brief Saving and loading a whole Agent (docs/checkpoints.md), exporting its
/// inference model for deployment (read back by bmpc/deploy/), and the configuration
/// either file records. A Trainer adds its own sections (its position and settings) to
/// the same files.

#include <filesystem>

#include "bmpc/agent/agent.hpp"
#include "bmpc/agent/config.hpp"
#include "bmpc/io/checkpoint.hpp"
#include "bmpc/io/config_text.hpp"
#include "bmpc/io/state.hpp"

namespace bmpc {

/// Saves the agent atomically and durably: a crash during the save leaves the previous
/// file intact. `with_buffer` adds the replay buffer (needed to resume training).
/// Throws NumericError (and leaves the file as it was) when the weights are not finite.
template <Dims D>
void save_checkpoint(const Agent<D>& agent, const std::filesystem::path& path, bool with_buffer = true) {
  if (!agent.weights_finite()) {
    throw NumericError("save_checkpoint: the weights are not finite; " + path.string() + " is left as it was");
  }
  io::CheckpointWriter out(io::FileHeader::of(io::FileKind::checkpoint, D, sizeof(float)));
  agent.write_sections(out, with_buffer);
  out.save(path);
}

/// Loads a checkpoint (file or bytes already read) into the agent. Throws
/// CheckpointError (naming the file and the reason) for a missing, truncated, corrupt
/// or mismatched file, in which case the agent is left exactly as it was. A replay
/// buffer of another capacity (a run of another length) is moved into this agent's,
/// oldest episodes first. Sections of a Trainer are ignored.
template <Dims D>
void load_checkpoint(Agent<D>& agent, const io::CheckpointReader& in) {
  in.require_kind(io::FileKind::checkpoint);
  auto staged = agent.check_sections(in);
  agent.apply_sections(in, std::move(staged));
}

/// Loads the checkpoint file at `path` into the agent (see the overload above).
template <Dims D>
void load_checkpoint(Agent<D>& agent, const std::filesystem::path& path) {
  load_checkpoint(agent, io::CheckpointReader(path));
}

/// Writes the agent's inference model and configuration as a small file for
/// deployment (bmpc::Policy, bmpc::load_model): no learner, no buffer. Atomic and
/// durable; throws NumericError (and leaves the file as it was) when the weights are
/// not finite.
template <Dims D>
void export_policy(const Agent<D>& agent, const std::filesystem::path& path) {
  if (!state::all_finite(agent.model())) {
    throw NumericError("export_policy: the weights are not finite; " + path.string() + " is left as it was");
  }
  io::CheckpointWriter out(io::FileHeader::of(io::FileKind::model, D, sizeof(float)));
  out.add_text("config.agent", io::config_to_text(agent.config()));
  io::write_state(out, agent.model());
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

}  // namespace bmpc
