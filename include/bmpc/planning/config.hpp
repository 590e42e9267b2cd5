#pragma once
/// \file
/// \brief MPPI hyperparameters (docs/algorithm.md §2) and the options of one plan.
/// Defaults are docs/algorithm.md's.

#include <chrono>
#include <cmath>
#include <string>

#include "bmpc/core/error.hpp"

namespace bmpc {

/// \brief Hyperparameters of MPPI planning with a policy prior. The discount comes from
/// the model (its value's γ), the policy's log-std bounds from the model's policy head,
/// and the threads from the ThreadPool the planner is given.
struct MppiConfig {
  int horizon = 3;           ///< H: planned steps (the agent's training windows are H + 1 long)
  int iterations = 6;        ///< MPPI iterations (+2 when action_dim >= 20)
  int num_samples = 512;     ///< candidate sequences per observation, policy ones included
  int num_pi_trajs = 24;     ///< of which sampled from the policy prior
  int b_pi_trajs = 0;        ///< of those, filled by the model's second policy (two-policy models)
  int terminal_policy = 0;   ///< the policy whose sample an action-value model is evaluated at, z_H
  int num_elites = 64;       ///< best sequences that form the new distribution
  double temperature = 0.5;  ///< w = exp(temperature · (G - max G))
  double min_std = 0.05;     ///< least σ of the sampling distribution
  double max_std = 2.0;      ///< largest σ, and the σ every plan starts from
  int chunk_columns = 256;   ///< samples per model call: keeps activations in cache (speed only)

  /// Iterations for an action size: +2 when action_dim >= 20 (docs/algorithm.md §2).
  int iterations_for(int action_dim) const { return iterations + (action_dim >= 20 ? 2 : 0); }

  /// Calls v.field(name, member, help) for every setting.
  template <typename V>
  void visit_fields(V&& v) {
    v.field("horizon", horizon, "planned steps H (also the length of the training windows, H + 1)");
    v.field("iterations", iterations, "MPPI iterations (+2 when the action has 20 or more dimensions)");
    v.field("num_samples", num_samples, "candidate action sequences per plan, policy ones included");
    v.field("num_pi_trajs", num_pi_trajs, "candidates sampled from the policy prior");
    v.field("b_pi_trajs", b_pi_trajs, "of those, from the second policy (two-policy models)");
    v.field("terminal_policy", terminal_policy, "policy sampled at z_H for an action-value terminal value (0 or 1)");
    v.field("num_elites", num_elites, "best candidates that refit the sampling distribution");
    v.field("temperature", temperature, "elite weights exp(temperature * (G - max G))");
    v.field("min_std", min_std, "least standard deviation of the sampling distribution");
    v.field("max_std", max_std, "largest (and initial) standard deviation of the sampling distribution");
    v.field("chunk_columns", chunk_columns, "candidates per model call (speed only)");
  }

  /// Throws ConfigError naming the first invalid hyperparameter.
  void validate() const {
    auto fail = [](const std::string& what) { throw ConfigError("MppiConfig: " + what); };
    if (horizon < 1) fail("horizon must be at least 1");
    if (iterations < 1) fail("iterations must be at least 1");
    if (num_samples < 1) fail("num_samples must be at least 1");
    if (num_pi_trajs < 0) fail("num_pi_trajs must be >= 0");
    if (b_pi_trajs < 0 || b_pi_trajs > num_pi_trajs) fail("b_pi_trajs must be in [0, num_pi_trajs]");
    if (terminal_policy != 0 && terminal_policy != 1) fail("terminal_policy must be 0 or 1");
    if (num_pi_trajs >= num_samples) {
      fail("num_pi_trajs (" + std::to_string(num_pi_trajs) + ") must be below num_samples (" +
           std::to_string(num_samples) + ")");
    }
    if (num_elites < 1) fail("num_elites must be at least 1");
    if (num_elites > num_samples) {
      fail("num_elites (" + std::to_string(num_elites) + ") must not exceed num_samples (" +
           std::to_string(num_samples) + ")");
    }
    if (!(temperature > 0.0) || !std::isfinite(temperature)) fail("temperature must be finite and > 0");
    if (!(min_std > 0.0)) fail("min_std must be > 0");
    if (!(min_std <= max_std) || !std::isfinite(max_std)) fail("min_std must not exceed max_std");
    if (chunk_columns < 1) fail("chunk_columns must be at least 1");
  }

  /// Equal when every setting is.
  friend bool operator==(const MppiConfig&, const MppiConfig&) = default;
};

/// Whether an acting plan adds exploration noise to its action.
enum class Noise {
  explore,  ///< a = clamp(a* + σ₀ ε, -1, 1): collecting data
  none,     ///< a = a*: evaluation and deployment
};

/// \brief Options of one acting plan.
struct PlanOptions {
  bool first_step = false;       ///< the episode's first step: no warm start from the previous plan
  Noise noise = Noise::explore;  ///< exploration noise on the returned action
  /// Stop the iterations when the next one would end later than this after the plan
  /// started (at least one always runs); zero: no limit.
  std::chrono::nanoseconds budget{0};
};

}  // namespace bmpc
