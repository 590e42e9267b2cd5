#pragma once
/// \file
/// \brief Evaluation as free functions over an Agent: an episode without exploration,
/// not stored, through the one episode loop (run_episode), and the mean return of
/// several. The Trainer evaluates with them; `bmpc-eval` and the deployment example run
/// a loaded model through the same loop and seeds.

#include <cstdint>
#include <span>
#include <utility>
#include <vector>

#include "bmpc/agent/agent.hpp"
#include "bmpc/agent/observer.hpp"
#include "bmpc/agent/rollout.hpp"
#include "bmpc/core/error.hpp"

namespace bmpc {

/// The reset seed of evaluation episode `episode` of evaluation `round` (the Trainer's
/// evaluation count; bmpc-eval's --seed): episodes no training run resets with.
constexpr std::uint64_t eval_seed(std::uint64_t round, std::uint64_t episode) noexcept {
  return 1'000'000'007ull + round * 1000 + episode;
}

/// The decision of `acting` (an Agent or an Actor) for `obs`, or nullptr when it has no
/// finite action for it (an Agent, even after restoring its last good weights; its act
/// throws NumericError then).
template <typename Acting>
auto try_act(Acting& acting, const typename Acting::Obs& obs, const ActOptions& options)
    -> const typename Acting::Decision* {
  try {
    return &acting.act(obs, options);
  } catch (const NumericError&) {
    return nullptr;
  }
}

/// \brief One evaluation episode of `policy` by `acting` (an Agent, or an Actor on its
/// weight snapshot): no exploration, not stored, from `env.reset(seed)`, at most
/// `episode_length` steps; `on_step` sees every step (RolloutStep). A non-finite
/// observation, reward or action ends it, named in the outcome.
template <typename Env, typename Acting, typename OnStep = IgnoreSteps>
EpisodeOutcome evaluate_episode(Acting& acting, long episode_length, Env& env, ActingPolicy policy,
                                std::uint64_t seed, OnStep&& on_step = {}) {
  return run_episode(
      env, seed, episode_length,
      [&](const typename Acting::Obs& obs, bool first) -> const typename Acting::Action* {
        const auto* d = try_act(acting, obs, {.policy = policy, .first_step = first, .noise = Noise::none});
        return d == nullptr ? nullptr : &d->action;
      },
      std::forward<OnStep>(on_step));
}

/// \brief One evaluation episode of the agent's `policy`, at most its episode length
/// (see the overload above).
template <typename Env, Dims D, typename OnStep = IgnoreSteps>
EpisodeOutcome evaluate_episode(Agent<D>& agent, Env& env, ActingPolicy policy, std::uint64_t seed,
                                OnStep&& on_step = {}) {
  return evaluate_episode(agent, agent.config().episode_length, env, policy, seed, std::forward<OnStep>(on_step));
}

/// \brief The mean return of `episodes` evaluation episodes of `policy`, seeded
/// eval_seed(round, e); episodes with a non-finite observation, reward or action are left
/// out (EvalResult::episodes counts the others).
template <typename Env, Dims D>
EvalResult evaluate(Agent<D>& agent, Env& env, ActingPolicy policy, int episodes, std::uint64_t round = 0) {
  std::vector<double> returns;
  for (int e = 0; e < episodes; ++e) {
    const EpisodeOutcome out = evaluate_episode(agent, env, policy, eval_seed(round, static_cast<std::uint64_t>(e)));
    if (out.bad == nullptr) returns.push_back(out.total);
  }
  return EvalResult::of(returns);
}

}  // namespace bmpc
