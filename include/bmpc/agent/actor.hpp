#pragma once
/// \file
/// \brief The acting half of online learning (docs/online.md): a weight snapshot, a
/// planner over it and a generator; it acts at the application's rate and records every
/// step into the queue to the learner, without allocating, throwing or waiting.

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <optional>

#include "bmpc/agent/agent.hpp"
#include "bmpc/online/transition_queue.hpp"
#include "bmpc/online/weight_exchange.hpp"

namespace bmpc {

/// Builds an Actor that shares its agent's planner and generator (lock-step only).
struct SharePlanner {};

/// \brief Acts with the newest weights the learner published and records each step.
/// act() takes a new snapshot only before it plans, so a plan sees one model throughout.
/// act(), begin_episode(), observe() and drop_episode() are noexcept and allocate
/// nothing; a record the full queue refuses is counted (SpscQueue::dropped()).
template <Dims D>
class Actor {
 public:
  using Model = bmpc::Model<D, float>;           ///< the inference model
  using Planner = Mppi<Model>;                   ///< the planner over it
  using Decision = typename Planner::Plan;       ///< what act() chose
  using Obs = Observation<D.obs>;                ///< one observation
  using Action = ActionVector<D.action>;         ///< one action, in [-1, 1]
  using Weights = online::WeightExchange<Model>;         ///< where its snapshots come from
  using Queue = online::TransitionQueue<D>;              ///< where its records go

  /// An actor with its own planner on `pool` (which must outlive it), seeded as the
  /// agent's own planner and generator are, so that its first random actions are the
  /// synchronous Trainer's.
  Actor(const Agent<D>& agent, Weights& weights, Queue& queue, ThreadPool& pool)
      : weights_(weights),
        queue_(queue),
        stores_plans_(agent.stores_plans()),
        own_planner_(std::in_place, weights.current(), agent.config().planner, pool, 1, agent.config().seed + 1),
        own_rng_(agent.config().seed + 2),
        planner_(&*own_planner_),
        rng_(&*own_rng_),
        chooser_(weights.current()) {}

  /// Lock-step: an actor that plans with the agent's own planner and generator, so that
  /// it acts exactly as Agent::act would. The agent must not act or update while this
  /// actor acts.
  Actor(Agent<D>& agent, Weights& weights, Queue& queue, SharePlanner)
      : weights_(weights),
        queue_(queue),
        stores_plans_(agent.stores_plans()),
        planner_(&agent.planner()),
        rng_(&agent.rng()),
        chooser_(weights.current()) {}

  Actor(const Actor&) = delete;
  Actor& operator=(const Actor&) = delete;

  /// \brief Chooses an action for `obs` with the newest complete snapshot (taken here,
  /// before planning). A non-finite observation, or a non-finite action from the
  /// snapshot, holds the previous action (zero at an episode's first step), counted in
  /// held_actions(); the action is always finite and in [-1, 1].
  const Decision& act(const Obs& obs, const ActOptions& options = {}) noexcept {
    if (weights_.acquire()) ++snapshots_;
    const bool first = options.first_step || !have_action_;
    if (obs.allFinite()) {
      obs_ = obs;  // s_t of the step observe() records next
      chooser_.choose(weights_.current(), *planner_, *rng_, obs, options, decision_);
      if (decision_.action.allFinite()) {
        decision_.action = decision_.action.cwiseMax(-1.0f).cwiseMin(1.0f);
        last_action_ = decision_.action;
        have_action_ = true;
        return decision_;
      }
      planner_->reset();  // the failed plan left a non-finite warm start
    }
    constexpr float nan = std::numeric_limits<float>::quiet_NaN();
    decision_.action = first ? Action::Zero().eval() : last_action_;
    decision_.mean.setConstant(nan);
    decision_.std.setConstant(nan);
    decision_.value = nan;
    decision_.iterations = 0;
    ++held_actions_;
    return decision_;
  }

  /// Starts an episode at its reset observation; `step` is the run's step count now.
  void begin_episode(const Obs& first, std::int64_t step) noexcept {
    ++episode_;
    t_ = 0;
    step_ = step;
    obs_ = first;
    have_action_ = false;
  }

  /// \brief Records the step of the last act(): the action it chose, then `reward` and the
  /// observation `next` it led to (`terminated`: a terminal state; `last`: the episode
  /// ends here, by termination, time limit or a reset from outside). A non-finite
  /// `next` or `reward` drops the episode (online::Mark::abort); the step still counts.
  void observe(const Obs& next, float reward, bool terminated, bool last) noexcept {
    record_.step = step_;
    record_.episode = episode_;
    record_.t = t_;
    record_.obs = obs_;
    record_.action = decision_.action;
    record_.reward = reward;
    record_.next = next;
    record_.terminated = terminated;
    if (stores_plans_) {
      record_.mean = decision_.mean;
      record_.std = decision_.std;
      record_.value = decision_.value;
    } else {  // no policy imitates: nothing of the plan is stored (docs/recipes.md §3.8)
      record_.mean.setConstant(std::numeric_limits<float>::quiet_NaN());
      record_.std.setConstant(std::numeric_limits<float>::quiet_NaN());
      record_.value = std::numeric_limits<float>::quiet_NaN();
    }
    const bool finite = next.allFinite() && std::isfinite(reward);
    record_.mark = !finite ? online::Mark::abort : last ? online::Mark::last : online::Mark::step;
    queue_.try_push(record_);
    ++step_;
    ++t_;
  }

  /// Drops the episode being recorded without a step (e.g. its reset observation was not
  /// finite, or the robot was stopped): the learner discards what it holds of it.
  void drop_episode() noexcept {
    record_.step = step_;
    record_.episode = episode_;
    record_.t = t_;
    record_.mark = online::Mark::drop;
    queue_.try_push(record_);
  }

  /// The version of the weights acted with (WeightExchange::publish's).
  std::int64_t weights_version() const noexcept { return weights_.current_version(); }
  /// Updates the learner has published that this actor has not yet acted with.
  long staleness() const noexcept { return static_cast<long>(weights_.published_version() - weights_.current_version()); }
  /// Snapshots taken so far.
  long snapshots() const noexcept { return snapshots_; }
  /// Actions held for a non-finite observation or action.
  long held_actions() const noexcept { return held_actions_; }
  /// The planner it acts with.
  Planner& planner() noexcept { return *planner_; }

 private:
  Weights& weights_;
  Queue& queue_;
  bool stores_plans_;
  std::optional<Planner> own_planner_;
  std::optional<Rng> own_rng_;
  Planner* planner_;
  Rng* rng_;
  Chooser<D> chooser_;
  Decision decision_;
  online::Transition<D> record_;
  Obs obs_ = Obs::Zero();
  Action last_action_ = Action::Zero();
  bool have_action_ = false;
  std::uint64_t episode_ = 0;
  std::int64_t t_ = 0, step_ = 0;
  long snapshots_ = 0, held_actions_ = 0;
};

}  // namespace bmpc
