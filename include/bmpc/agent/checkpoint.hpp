#pragma once
/// \file
/// \brief Saving and loading an Agent (docs/checkpoints.md) as free functions over it:
/// the agent's own checkpoints, the training checkpoints that add a Trainer's settings
/// and position to the same file, and the export of its inference model for deployment.

#include <filesystem>
#include <string>
#include <utility>

#include "bmpc/agent/agent.hpp"
#include "bmpc/agent/config.hpp"
#include "bmpc/agent/observer.hpp"
#include "bmpc/agent/trainer_config.hpp"
#include "bmpc/core/error.hpp"
#include "bmpc/io/checkpoint.hpp"
#include "bmpc/io/config_text.hpp"
#include "bmpc/io/state.hpp"

namespace bmpc {

namespace detail {
// Writes the agent's sections (with the buffer when `with_buffer`), then what `more`
// adds, atomically and durably; refuses non-finite weights, leaving the file as it was.
template <Dims D, typename More>
void save_agent_file(const Agent<D>& agent, const std::filesystem::path& path, bool with_buffer, More&& more) {
  if (!agent.weights_finite()) {
    throw NumericError("save_checkpoint: the weights are not finite; " + path.string() + " is left as it was");
  }
  io::CheckpointWriter out(io::FileHeader::of(io::FileKind::checkpoint, D, sizeof(float)));
  agent.write_sections(out, with_buffer);
  more(out);
  out.save(path);
}

// Validates the agent's sections and the state of `more...`, then applies both: a file
// that fails validation changes nothing.
template <Dims D, typename... More>
void load_agent_file(Agent<D>& agent, const io::CheckpointReader& in, More&... more) {
  in.require_kind(io::FileKind::checkpoint);
  auto staged = agent.check_sections(in);
  if constexpr (sizeof...(More) > 0) io::check_state(in, more...);
  agent.apply_sections(in, std::move(staged));
  if constexpr (sizeof...(More) > 0) io::read_state(in, more...);
}
}  // namespace detail

/// Saves the agent atomically and durably: a crash during the save leaves the previous
/// file intact. `with_buffer` adds the replay buffer (needed to resume training).
/// Throws NumericError (and leaves the file as it was) when the weights are not finite.
template <Dims D>
void save_checkpoint(const Agent<D>& agent, const std::filesystem::path& path, bool with_buffer = true) {
  detail::save_agent_file(agent, path, with_buffer, [](io::CheckpointWriter&) {});
}

/// Loads a checkpoint (file or bytes already read) into the agent. Throws
/// CheckpointError (naming the file and the reason) for a missing, truncated, corrupt
/// or mismatched file, in which case the agent is left exactly as it was. A replay
/// buffer of another capacity (a run of another length) is moved into this agent's,
/// oldest episodes first. Sections of a Trainer are ignored.
template <Dims D>
void load_checkpoint(Agent<D>& agent, const io::CheckpointReader& in) {
  detail::load_agent_file(agent, in);
}

/// Loads the checkpoint file at `path` into the agent (see the overload above).
template <Dims D>
void load_checkpoint(Agent<D>& agent, const std::filesystem::path& path) {
  load_checkpoint(agent, io::CheckpointReader(path));
}

/// \brief Writes a training checkpoint atomically and durably: the agent's sections
/// (with the replay buffer when `config.checkpoint_buffer`), the trainer's settings
/// ("config.trainer") and its position `at`. Throws NumericError when the weights are
/// not finite, leaving the file as it was.
template <Dims D>
void save_training_checkpoint(const Agent<D>& agent, const TrainerConfig& config, const RunState& at,
                              const std::filesystem::path& path) {
  detail::save_agent_file(agent, path, config.checkpoint_buffer, [&](io::CheckpointWriter& out) {
    out.add_text("config.trainer", io::config_to_text(config));
    io::write_state(out, at);
  });
}

/// \brief Loads a training checkpoint into `agent` and returns the trainer's position:
/// the agent's sections and the position are validated first, then applied (a file
/// that fails validation changes nothing and throws CheckpointError naming the file
/// and the reason).
template <Dims D>
RunState load_training_checkpoint(Agent<D>& agent, const io::CheckpointReader& in) {
  RunState at;
  detail::load_agent_file(agent, in, at);
  return at;
}

/// Loads the training checkpoint at `path` (see the overload above).
template <Dims D>
RunState load_training_checkpoint(Agent<D>& agent, const std::filesystem::path& path) {
  return load_training_checkpoint(agent, io::CheckpointReader(path));
}

/// The trainer's position a training checkpoint records, validated; throws
/// CheckpointError when it is missing or malformed.
inline RunState read_run_state(const io::CheckpointReader& in) {
  in.require_kind(io::FileKind::checkpoint);
  RunState at;
  io::check_state(in, at);
  io::read_state(in, at);
  return at;
}

/// The settings a training checkpoint records ("config.trainer"); throws CheckpointError
/// when they are missing or malformed.
inline TrainerConfig read_trainer_config(const io::CheckpointReader& in) {
  return io::read_config<TrainerConfig>(in, "config.trainer");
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
  return io::read_config<AgentConfig>(in, "config.agent");
}

}  // namespace bmpc
