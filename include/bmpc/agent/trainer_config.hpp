#pragma once
/// \file
/// \brief The training loop's settings (TrainerConfig), apart from the loop itself so
/// that programs can build and check a run's configuration without the agent.

#include <cstdint>
#include <filesystem>
#include <string>

#include "bmpc/core/error.hpp"

namespace bmpc {

/// \brief Settings of the training loop: run length, evaluation, checkpoints. What
/// belongs to one process (the progress line's stream, a stop flag) is an observer
/// added to the Trainer (ProgressLine, StopFlag), not a setting.
struct TrainerConfig {
  long total_steps = 100'000;    ///< environment (agent) steps
  long eval_every = 50'000;      ///< steps between evaluations (also at step 0)
  int eval_episodes = 10;        ///< episodes per evaluation; 0: no evaluation
  bool eval_network_policy = true;  ///< also evaluate the network policy alone
  std::string task;              ///< the task's name, recorded in checkpoints (may be empty)
  std::string preset;            ///< the name of the model preset the sizes came from, recorded (may be empty)
  std::filesystem::path output_dir;  ///< metrics.csv, checkpoint.bin and policy.bin; empty: none
  long checkpoint_every = 0;     ///< steps between checkpoints (at episode ends); 0: at the end only
  bool checkpoint_buffer = true; ///< include the replay buffer (needed to resume)
  bool export_policy = true;     ///< write policy.bin (export_policy) beside every checkpoint
  long stop_at = -1;             ///< stop at the first episode end at or after this step
  std::uint64_t env_seed = 0;    ///< training episode e resets with env_seed + e
  /// Write plan_ms, steps_per_s and wall_s to metrics.csv. Without them two runs with
  /// the same seeds and thread count write identical files.
  bool timing_columns = true;
  /// A non-finite observation or reward drops its episode (not stored, not averaged)
  /// and is counted; this many dropped episodes in a row stop the run with NumericError.
  int max_dropped_in_a_row = 3;

  /// Calls v.field(name, member, help) for the settings a checkpoint records (not the
  /// output folder, stop_at and timing_columns, which belong to one process).
  template <typename V>
  void visit_fields(V&& v) {
    v.field("task", task, "the task's name");
    v.field("preset", preset, "the model preset the sizes came from");
    v.field("total_steps", total_steps, "environment (agent) steps of the run");
    v.field("eval_every", eval_every, "steps between evaluations");
    v.field("eval_episodes", eval_episodes, "episodes per evaluation and policy (0: none)");
    v.field("eval_network_policy", eval_network_policy, "also evaluate the network policy alone");
    v.field("checkpoint_every", checkpoint_every, "steps between checkpoints (0: at the end only)");
    v.field("checkpoint_buffer", checkpoint_buffer, "include the replay buffer in checkpoints");
    v.field("export_policy", export_policy, "write policy.bin beside every checkpoint");
    v.field("env_seed", env_seed, "training episode e resets the environment with env_seed + e");
    v.field("max_dropped_in_a_row", max_dropped_in_a_row, "non-finite episodes in a row that stop the run");
  }

  /// Throws ConfigError naming the first out-of-range value.
  void validate() const {
    if (total_steps < 1) throw ConfigError("TrainerConfig: total_steps must be at least 1");
    if (eval_every < 1) throw ConfigError("TrainerConfig: eval_every must be at least 1");
    if (eval_episodes < 0) throw ConfigError("TrainerConfig: eval_episodes must be >= 0");
    if (checkpoint_every < 0) throw ConfigError("TrainerConfig: checkpoint_every must be >= 0");
    if (max_dropped_in_a_row < 1) throw ConfigError("TrainerConfig: max_dropped_in_a_row must be at least 1");
  }
};

}  // namespace bmpc
