#pragma once
/// \file
/// \brief The agent's configuration (docs/algorithm.md §5, §6): the model's, the
/// learner's and the planner's, and what the agent itself decides. Each setting has one
/// home: the discount and the policy's log-std bounds are the model's, the horizon is
/// the planner's, the episode length is the agent's (and the trainer enforces it).

#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "bmpc/core/error.hpp"
#include "bmpc/deploy/config.hpp"
#include "bmpc/io/config_text.hpp"
#include "bmpc/learn/config.hpp"
#include "bmpc/model/config.hpp"
#include "bmpc/model/recipe.hpp"
#include "bmpc/nn/precision.hpp"
#include "bmpc/planning/config.hpp"

namespace bmpc {

/// Who chooses the action.
enum class ActingPolicy {
  planner,  ///< MPPI with the policy prior (the MPC policy)
  network,  ///< the network policy alone
  random,   ///< uniform in [-1, 1] (the seed phase)
};

/// \brief Everything an Agent needs besides its sizes. Defaults are
/// docs/algorithm.md's; `resolved()` fills the values derived from the episode length
/// and the run length.
struct AgentConfig {
  /// The recipe whose switches this configuration started from (apply_recipe); recorded
  /// in checkpoints, which refuse to load into an agent of another recipe.
  Recipe recipe = Recipe::bmpc;
  ModelConfig model;              ///< what the weights mean: discount, two-hot support, policy heads
  LearnerConfig learner;          ///< the update's hyperparameters
  MppiConfig planner;             ///< the planner; its horizon is also the training windows' H
  int batch_size = 256;           ///< sequences per update
  int reanalyze_interval = 10;    ///< every k-th non-pretraining update reanalyses
  int reanalyze_batch_size = 20;  ///< sequences re-planned per reanalysis
  int reanalyze_horizon = 3;      ///< steps re-planned per sequence (≤ planner.horizon)
  int episode_length = 500;       ///< agent steps per episode: sets γ and the seed phase; the trainer's time limit
  long seed_steps = -1;           ///< -1: max(1000, 5 · episode_length)
  long buffer_capacity = -1;      ///< records; -1: min(1e6, total steps) plus reset records
  std::uint64_t seed = 1;         ///< learner generator seed; planner seed + 1, agent seed + 2
  /// The products of acting and reanalysis (the planner's model calls and the network
  /// policy's): fp32, or bf16 with the weights rounded after every update (nn/bf16.hpp).
  /// The update itself is fp32 either way.
  nn::Precision precision = nn::Precision::fp32;
  /// Training across processes (docs/distributed.md): updates between the checks that
  /// every rank holds the same weights; 0: never.
  long weight_check_every = 1000;

  /// Calls v.field(name, member, help) for every setting, nested ones as "model.…",
  /// "learner.…" and "planner.…".
  template <typename V>
  void visit_fields(V&& v) {
    v.field("recipe", recipe, "learning recipe: bmpc, tdmpc2, variant1, variant2, variant3, variant3_released");
    io::visit_prefixed(model, v, "model.");
    io::visit_prefixed(learner, v, "learner.");
    io::visit_prefixed(planner, v, "planner.");
    v.field("batch_size", batch_size, "sequences per update");
    v.field("reanalyze_interval", reanalyze_interval, "every k-th update after pretraining reanalyses");
    v.field("reanalyze_batch_size", reanalyze_batch_size, "sequences re-planned per reanalysis (0: none)");
    v.field("reanalyze_horizon", reanalyze_horizon, "steps re-planned per reanalysed sequence");
    v.field("episode_length", episode_length, "agent steps per episode (sets the discount and the seed phase)");
    v.field("seed_steps", seed_steps, "random-action steps before the first update; -1: max(1000, 5 x episode length)");
    v.field("buffer_capacity", buffer_capacity, "replay buffer records; -1: the run's steps (at most 1e6) plus resets");
    v.field("seed", seed, "seed of the learner (planner: seed + 1, agent: seed + 2)");
    v.field("precision", precision, "products of the plans and the acting network policy: fp32 or bf16 (the update stays fp32)");
    v.field("weight_check_every", weight_check_every,
            "updates between the checks that every rank holds the same weights (several processes; 0: never)");
  }

  /// The settings a deployed model of this agent is used with: its model's and its planner's.
  DeployConfig deploy() const { return {model, planner}; }

  /// Fills the derived defaults for a run of `total_steps` (γ from the episode length
  /// unless set, the seed phase, the buffer capacity) and validates everything.
  AgentConfig resolved(long total_steps) const {
    AgentConfig c = *this;
    if (c.episode_length < 1) throw ConfigError("AgentConfig: episode_length must be at least 1");
    if (total_steps < 1) throw ConfigError("AgentConfig: total_steps must be at least 1");
    if (c.model.discount < 0) c.model.discount = discount_from_episode_length(c.episode_length);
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
    learner.validate();
    planner.validate();
    if (batch_size < 1) fail("batch_size must be at least 1");
    if (weight_check_every < 0) fail("weight_check_every must be >= 0");
    if (reanalyze_interval < 1) fail("reanalyze_interval must be at least 1");
    if (reanalyze_batch_size < 0 || reanalyze_batch_size > batch_size) {
      fail("reanalyze_batch_size must be in [0, batch_size]");
    }
    if (reanalyze_horizon < 1 || reanalyze_horizon > planner.horizon) {
      fail("reanalyze_horizon must be in [1, planner.horizon]");
    }
    if (episode_length < 1) fail("episode_length must be at least 1");
    if (seed_steps < 0) fail("seed_steps must be >= 0 (call resolved() to derive it)");
    if (buffer_capacity < planner.horizon + 1) fail("buffer_capacity must hold at least one window");
  }

  /// Equal when every setting is.
  friend bool operator==(const AgentConfig&, const AgentConfig&) = default;
};

namespace detail {
// The address of every field of a configuration, in visit_fields order.
struct FieldAddresses {
  std::vector<const void*> at;
  template <typename T>
  void field(std::string_view, T& value, const char*) {
    at.push_back(&value);
  }
};

// Compares every field with the same field of another configuration (its FieldAddresses)
// and keeps the first that differs, as the two `name = value` lines.
struct FieldComparer {
  const std::vector<const void*>& other;
  std::size_t next = 0;
  std::pair<std::string, std::string> differ{};
  template <typename T>
  void field(std::string_view name, T& value, const char*) {
    T that = *static_cast<const T*>(other[next++]);  // the same field of the other: the same type
    if (!differ.first.empty() || value == that) return;
    io::detail::Writer mine, theirs;
    mine.field(name, value, "");
    theirs.field(name, that, "");
    mine.text.pop_back();  // the newline
    theirs.text.pop_back();
    differ = {std::move(mine.text), std::move(theirs.text)};
  }
};

// The first field, in visit_fields order, whose values differ between two configurations
// of one type, as its two `name = value` lines (a's, then b's); two empty strings when
// every field is equal. Both are walked by the configuration's own visitor.
template <typename Config>
std::pair<std::string, std::string> first_difference(Config a, Config b) {
  FieldAddresses of_b;
  b.visit_fields(of_b);
  FieldComparer compare{of_b.at};
  a.visit_fields(compare);
  return std::move(compare.differ);
}
}  // namespace detail

/// \brief Sets the run-time switches of recipe `r` (recipe_spec, docs/recipes.md §2) in
/// `c`, and its label: the value target, each policy's objective and head, the planner's
/// policy slots. The value net and the number of policies are the Dims' (recipe_dims).
inline AgentConfig apply_recipe(AgentConfig c, Recipe r) {
  const RecipeSpec spec = recipe_spec(r);
  const PolicyHead bmpc_head{};  // clamped, [-3, 1], exploration [-2, 1]
  const PolicyHead tdmpc2_head{.kind = HeadKind::tdmpc2, .log_std = {-10.0, 2.0}, .explore_log_std = {-10.0, 2.0}};
  c.recipe = r;
  c.model.policy = spec.head == HeadKind::tdmpc2 ? tdmpc2_head : bmpc_head;
  c.model.policy_b = bmpc_head;
  c.learner = recipe_learner(r, c.learner);
  c.planner.b_pi_trajs = spec.b_pi_slots_divisor == 0 ? 0 : c.planner.num_pi_trajs / spec.b_pi_slots_divisor;
  c.planner.terminal_policy = 0;
  return c;
}

}  // namespace bmpc
