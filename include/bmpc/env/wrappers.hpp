#pragma once
/// \file
/// \brief Environment wrappers: action repeat (rewards summed), a time limit, and a
/// simulator run in wall-clock time as a robot runs (RealTime).

#include <chrono>
#include <cstdint>
#include <functional>
#include <thread>
#include <utility>

#include "bmpc/core/error.hpp"
#include "bmpc/env/environment.hpp"
#include "bmpc/math/statistics.hpp"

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

/// \brief Runs a simulated environment as a robot runs: one inner step per control
/// period of wall-clock time, whoever is late. The period starting at a tick uses the
/// latest action that arrived in it; when the period ends before a new action arrives,
/// it ran on the previous action, held (late_actions() counts these periods). step()
/// returns at the next tick with the observation there and the rewards of every period
/// since the last step. loop_periods() holds the control loop's periods: the times
/// between the arrivals of two actions of an episode. A period of 0 runs the inner
/// environment as it is, unpaced.
/// \tparam E the wrapped Environment; one of its steps is one control period
template <Environment E>
class RealTime {
 public:
  static constexpr int obs_dim = E::obs_dim;        ///< observation size of E
  static constexpr int action_dim = E::action_dim;  ///< action size of E
  using Clock = std::chrono::steady_clock;          ///< the wall clock
  /// The time now (replaceable for tests: set_clock).
  using Now = std::function<Clock::time_point()>;
  /// Waits until a time (replaceable for tests: set_clock).
  using SleepUntil = std::function<void(Clock::time_point)>;

  /// Wraps `env` with a control period of `period` (0: unpaced); ConfigError if negative.
  RealTime(E env, std::chrono::nanoseconds period) : env_(std::move(env)), period_(period) {
    if (period.count() < 0) throw ConfigError("RealTime: the control period must not be negative");
  }

  /// Replaces the clock and the wait (a test's simulated time).
  void set_clock(Now now, SleepUntil sleep_until) {
    now_ = std::move(now);
    sleep_until_ = std::move(sleep_until);
  }

  /// Resets the inner environment; the first period starts now, holding a zero action.
  Observation<obs_dim> reset(std::uint64_t seed) {
    Observation<obs_dim> obs = env_.reset(seed);
    held_.setZero();
    tick_ = now_();
    have_arrival_ = false;
    return obs;
  }

  /// Applies `action` as the period it arrived in allows (see the class), then waits for
  /// the next tick.
  StepResult<obs_dim> step(const ActionVector<action_dim>& action) {
    if (period_.count() == 0) return env_.step(action);
    const Clock::time_point arrival = now_();
    if (have_arrival_) loop_periods_.add(std::chrono::duration<double>(arrival - last_arrival_).count());
    last_arrival_ = arrival;
    have_arrival_ = true;
    StepResult<obs_dim> out;
    double total = 0.0;
    // Periods that ended before the action arrived ran on the held one.
    while (now_() >= tick_ + period_) {
      out = env_.step(held_);
      total += out.reward;
      tick_ += period_;
      ++late_;
      if (out.terminated || out.truncated) {
        out.reward = total;
        return out;
      }
    }
    out = env_.step(action);
    out.reward += total;
    held_ = action;
    tick_ += period_;
    sleep_until_(tick_);
    return out;
  }

  /// Control periods that ran on a held action because the new one was late.
  long late_actions() const noexcept { return late_; }
  /// The control loop's periods in seconds: the time from one action's arrival to the
  /// next one's within an episode (one control period while the actions are on time).
  const DurationHistogram& loop_periods() const noexcept { return loop_periods_; }
  /// The control period (0: unpaced).
  std::chrono::nanoseconds period() const noexcept { return period_; }
  /// The wrapped environment.
  E& inner() noexcept { return env_; }
  /// The wrapped environment.
  const E& inner() const noexcept { return env_; }

 private:
  E env_;
  std::chrono::nanoseconds period_;
  Now now_ = [] { return Clock::now(); };
  SleepUntil sleep_until_ = [](Clock::time_point t) { std::this_thread::sleep_until(t); };
  ActionVector<action_dim> held_ = ActionVector<action_dim>::Zero();
  Clock::time_point tick_{}, last_arrival_{};
  bool have_arrival_ = false;
  long late_ = 0;
  DurationHistogram loop_periods_;
};

}  // namespace bmpc
