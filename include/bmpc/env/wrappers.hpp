#pragma once
/// \file
/// \brief Environment wrappers: action repeat (rewards summed) and a time limit.

#include <cstdint>
#include <utility>

#include "bmpc/core/error.hpp"
#include "bmpc/env/environment.hpp"

namespace bmpc {

/// \brief Repeats every action `repeat` times, summing the rewards; stops early when the
/// inner episode ends.
/// \tparam E the wrapped Environment
template <Environment E>
class ActionRepeat {
 public:
  static constexpr int obs_dim = E::obs_dim;        ///< observation size of E
  static constexpr int action_dim = E::action_dim;  ///< action size of E

  /// Wraps `env`; throws ConfigError unless `repeat` is at least 1.
  explicit ActionRepeat(E env, int repeat = 2) : env_(std::move(env)), repeat_(repeat) {
    if (repeat < 1) throw ConfigError("ActionRepeat: repeat must be at least 1");
  }

  /// Resets the inner environment.
  Observation<obs_dim> reset(std::uint64_t seed) { return env_.reset(seed); }

  /// Applies `action` up to repeat() times; returns the last result with the rewards summed.
  StepResult<obs_dim> step(const ActionVector<action_dim>& action) {
    StepResult<obs_dim> out;
    double total = 0.0;
    for (int i = 0; i < repeat_; ++i) {
      out = env_.step(action);
      total += out.reward;
      if (out.terminated || out.truncated) break;
    }
    out.reward = total;
    return out;
  }

  /// The wrapped environment.
  E& inner() noexcept { return env_; }
  /// The wrapped environment.
  const E& inner() const noexcept { return env_; }
  /// How many times each action is applied.
  int repeat() const noexcept { return repeat_; }

 private:
  E env_;
  int repeat_;
};

/// \brief Ends (truncates) an episode after `max_steps` steps.
/// \tparam E the wrapped Environment
template <Environment E>
class TimeLimit {
 public:
  static constexpr int obs_dim = E::obs_dim;        ///< observation size of E
  static constexpr int action_dim = E::action_dim;  ///< action size of E

  /// Wraps `env`; throws ConfigError unless `max_steps` is at least 1.
  TimeLimit(E env, int max_steps) : env_(std::move(env)), max_steps_(max_steps) {
    if (max_steps < 1) throw ConfigError("TimeLimit: max_steps must be at least 1");
  }

  /// Resets the step count and the inner environment.
  Observation<obs_dim> reset(std::uint64_t seed) {
    steps_ = 0;
    return env_.reset(seed);
  }

  /// Steps the inner environment; sets `truncated` from step max_steps on unless terminated.
  StepResult<obs_dim> step(const ActionVector<action_dim>& action) {
    StepResult<obs_dim> out = env_.step(action);
    if (++steps_ >= max_steps_ && !out.terminated) out.truncated = true;
    return out;
  }

  /// Steps after which an episode is truncated.
  int max_steps() const noexcept { return max_steps_; }
  /// Steps since the last reset.
  int steps() const noexcept { return steps_; }
  /// The wrapped environment.
  E& inner() noexcept { return env_; }

 private:
  E env_;
  int max_steps_;
  int steps_ = 0;
};

}  // namespace bmpc
