#pragma once
/// \file
/// \brief The agent's hyperparameters (spec §5, §6) around the model and planner ones.

#include <algorithm>
#include <cstdint>
#include <string>

#include "bmpc/error.hpp"
#include "bmpc/model/config.hpp"
#include "bmpc/planning/config.hpp"

namespace bmpc {

/// \brief Everything an Agent needs besides its sizes. Defaults are the spec's;
/// `resolved()` fills the values the spec derives from the episode length and run length.
struct AgentConfig {
  ModelConfig model;              ///< world model and update
  MppiConfig planner;             ///< planner (its horizon must equal model.horizon)
  int batch_size = 256;           ///< sequences per update
  int reanalyze_interval = 10;    ///< every k-th non-pretraining update reanalyses
  int reanalyze_batch_size = 20;  ///< sequences re-planned per reanalysis
  int reanalyze_horizon = 3;      ///< steps re-planned per sequence (≤ horizon)
  int episode_length = 500;       ///< agent steps per episode: sets γ and the seed phase
  long seed_steps = -1;           ///< -1: max(1000, 5 · episode_length)
  long buffer_capacity = -1;      ///< records; -1: min(1e6, total steps) plus reset records
  std::uint64_t seed = 1;         ///< model generator seed; planner seed + 1, agent seed + 2

  /// Fills the derived defaults for a run of `total_steps`, sets γ from the episode
  /// length in the model and planner, and validates everything.
  AgentConfig resolved(long total_steps) const {
    AgentConfig c = *this;
    if (c.episode_length < 1) throw ConfigError("AgentConfig: episode_length must be at least 1");
    if (total_steps < 1) throw ConfigError("AgentConfig: total_steps must be at least 1");
    const double discount = discount_from_episode_length(c.episode_length);
    c.model.discount = discount;
    c.planner.discount = discount;
    if (c.seed_steps < 0) c.seed_steps = std::max<long>(1000, 5L * c.episode_length);
    if (c.buffer_capacity < 0) {
      // Each episode adds its reset record to its steps.
      const long steps = std::min<long>(1'000'000, total_steps);
      c.buffer_capacity = steps + steps / c.episode_length + 1;
    }
    c.validate();
    return c;
  }

  /// Throws ConfigError naming the first invalid value; the -1 defaults must be resolved first.
  void validate() const {
    auto fail = [](const std::string& what) { throw ConfigError("AgentConfig: " + what); };
    model.validate();
    planner.validate();
    if (planner.horizon != model.horizon) fail("planner.horizon must equal model.horizon");
    if (batch_size < 1) fail("batch_size must be at least 1");
    if (reanalyze_interval < 1) fail("reanalyze_interval must be at least 1");
    if (reanalyze_batch_size < 0 || reanalyze_batch_size > batch_size) {
      fail("reanalyze_batch_size must be in [0, batch_size]");
    }
    if (reanalyze_horizon < 1 || reanalyze_horizon > model.horizon) {
      fail("reanalyze_horizon must be in [1, horizon]");
    }
    if (episode_length < 1) fail("episode_length must be at least 1");
    if (seed_steps < 0) fail("seed_steps must be >= 0 (call resolved() to derive it)");
    if (buffer_capacity < model.horizon + 1) fail("buffer_capacity must hold at least one window");
  }
};

}  // namespace bmpc
