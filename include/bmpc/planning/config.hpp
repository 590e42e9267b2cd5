#pragma once
/// \file
/// \brief MPPI hyperparameters (spec §2). Defaults are the spec's.

#include <cmath>
#include <string>

#include "bmpc/error.hpp"
#include "bmpc/math/gaussian.hpp"

namespace bmpc {

/// \brief Hyperparameters of MPPI planning with a policy prior.
struct MppiConfig {
  int horizon = 3;           ///< H: planned steps
  int iterations = 6;        ///< MPPI iterations (+2 when action_dim >= 20)
  int num_samples = 512;     ///< candidate sequences per observation, policy ones included
  int num_pi_trajs = 24;     ///< of which sampled from the policy prior
  int num_elites = 64;       ///< best sequences that form the new distribution
  double temperature = 0.5;  ///< w = exp(temperature · (G - max G))
  double min_std = 0.05;     ///< least σ of the sampling distribution
  double max_std = 2.0;      ///< largest σ, and the σ every plan starts from
  double discount = 0.99;    ///< γ of the value estimate
  int threads = 1;           ///< worker threads over samples (1: plan on the caller's thread)
  int chunk_columns = 256;   ///< samples per model call: keeps activations in cache
  LogStdBounds log_std{-3.0, 1.0};          ///< policy prior of acting plans
  LogStdBounds explore_log_std{-2.0, 1.0};  ///< policy prior of batch (reanalysis) plans

  /// Iterations for an action size: +2 when action_dim >= 20 (spec §2).
  int iterations_for(int action_dim) const { return iterations + (action_dim >= 20 ? 2 : 0); }

  /// Throws ConfigError naming the first invalid hyperparameter.
  void validate() const {
    auto fail = [](const std::string& what) { throw ConfigError("MppiConfig: " + what); };
    if (horizon < 1) fail("horizon must be at least 1");
    if (iterations < 1) fail("iterations must be at least 1");
    if (num_samples < 1) fail("num_samples must be at least 1");
    if (num_pi_trajs < 0) fail("num_pi_trajs must be >= 0");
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
    if (!(discount > 0.0 && discount <= 1.0)) fail("discount must be in (0, 1]");
    if (threads < 1) fail("threads must be at least 1");
    if (chunk_columns < 1) fail("chunk_columns must be at least 1");
    log_std.validate();
    explore_log_std.validate();
  }
};

}  // namespace bmpc
