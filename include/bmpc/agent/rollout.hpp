#pragma once
/// \file
/// \brief The one episode loop (docs/design.md, "The Agent and the Trainer"): reset, then
/// act and step until the episode ends or reaches its length, stopping at the first
/// non-finite observation, reward or action. Training, evaluation, `bmpc-eval` and the
/// deployment example all run their episodes through it; what each does with a step
/// (record it, update, render a frame) is the callback's.

#include <cmath>
#include <cstdint>
#include <type_traits>
#include <utility>

#include "bmpc/env/environment.hpp"

namespace bmpc {

/// \brief One moment of an episode, as run_episode() reports it: right after the reset
/// (steps = 0) and after every step, or when no action came.
/// \tparam Obs    the observation type
/// \tparam Result the environment's step result type
template <typename Obs, typename Result>
struct RolloutStep {
  long steps = 0;                  ///< environment steps taken (0: right after the reset)
  const Obs& observation;          ///< the latest observation (the reset's, or the step's)
  const Result* result = nullptr;  ///< the step just taken; nullptr at the reset and when no action came
  const char* bad = nullptr;       ///< what was not finite ("observation", "reward", …), or nullptr
  bool last = false;               ///< the episode ends here (done, non-finite, or at its length)
};

/// How an episode ended.
struct EpisodeOutcome {
  double total = 0;           ///< the sum of its rewards (up to the non-finite value, if any)
  long steps = 0;             ///< environment steps taken
  const char* bad = nullptr;  ///< what was not finite, or nullptr: the episode is complete
  long bad_at = 0;            ///< with `bad`: the steps taken before the one that produced it
  bool terminated = false;    ///< it ended in a terminal state
  bool stopped = false;       ///< a stop request ended it (at its last step)
};

/// What is not finite in a step's result ("observation", "reward"), or nullptr. The
/// reward is checked as the float a replay buffer stores.
template <typename Result>
const char* non_finite(const Result& result) {
  if (!result.observation.allFinite()) return "observation";
  if (!std::isfinite(static_cast<float>(result.reward))) return "reward";
  return nullptr;
}

/// A stop request that never comes.
struct NeverStop {
  /// False.
  constexpr bool operator()() const noexcept { return false; }
};

/// A callback that does nothing with a step.
struct IgnoreSteps {
  /// Does nothing.
  template <typename Step>
  void operator()(const Step&) const noexcept {}
};

/// \brief Runs one episode of `env` from `env.reset(seed)` for at most `max_steps` steps.
/// `act(obs, first_step)` returns a pointer to the action to take (nullptr: there is
/// none, "action (for a finite observation)"); `on_step(RolloutStep)` sees the reset and
/// every step. The episode ends when the environment terminates or truncates it, at
/// `max_steps` (the time limit: an environment that never ends an episode cannot hang
/// the loop), at the first non-finite observation, reward or action, which the outcome
/// names, or when `stop()` is true after a step: that step is the last (`stopped`), so
/// that no action follows a request made while it ran.
template <typename Env, typename Act, typename OnStep = IgnoreSteps, typename Stop = NeverStop>
EpisodeOutcome run_episode(Env& env, std::uint64_t seed, long max_steps, Act&& act, OnStep&& on_step = {},
                           Stop&& stop = {}) {
  using Obs = Observation<Env::obs_dim>;
  using Result = std::remove_cvref_t<decltype(env.step(std::declval<const ActionVector<Env::action_dim>&>()))>;
  using Step = RolloutStep<Obs, Result>;
  EpisodeOutcome out;
  Obs obs = env.reset(seed);
  if (!obs.allFinite()) out.bad = "observation (at reset)";
  on_step(Step{.steps = 0, .observation = obs, .result = nullptr, .bad = out.bad, .last = out.bad != nullptr});
  for (bool first = true; out.bad == nullptr; first = false) {
    const auto* action = act(std::as_const(obs), first);
    if (action == nullptr) {
      out.bad = "action (for a finite observation)";
      out.bad_at = out.steps;
      on_step(Step{.steps = out.steps, .observation = obs, .result = nullptr, .bad = out.bad, .last = true});
      break;
    }
    const Result result = env.step(*action);
    ++out.steps;
    const char* bad = non_finite(result);
    bool done = false;
    if (bad == nullptr) {
      out.total += result.reward;
      obs = result.observation;
      out.terminated = result.terminated;
      done = result.terminated || result.truncated || out.steps >= max_steps;
      if (!done && stop()) done = out.stopped = true;
    } else {
      out.bad = bad;
      out.bad_at = out.steps - 1;
    }
    on_step(Step{.steps = out.steps, .observation = result.observation, .result = &result, .bad = bad,
                 .last = done || bad != nullptr});
    if (done) break;
  }
  return out;
}

}  // namespace bmpc
