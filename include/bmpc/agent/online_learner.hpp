#pragma once
/// \file
/// \brief The learning half of online learning (docs/online.md): it takes the actor's
/// records from the queue into episodes and the replay buffer, runs the updates the
/// update-to-data ratio makes due (with the agent's reanalysis), publishes weights for
/// the actor and writes the checkpoints, on a thread of its own or, in lock-step, where
/// the synchronous Trainer would.

#include <atomic>
#include <cstdint>
#include <exception>
#include <filesystem>
#include <mutex>
#include <optional>
#include <stop_token>
#include <string>
#include <utility>

#include "bmpc/agent/agent.hpp"
#include "bmpc/agent/checkpoint.hpp"
#include "bmpc/agent/observer.hpp"
#include "bmpc/agent/trainer_config.hpp"
#include "bmpc/core/error.hpp"
#include "bmpc/online/transition_queue.hpp"
#include "bmpc/online/weight_exchange.hpp"

namespace bmpc {

/// How Trainer::run_online drives the actor and the learner.
enum class OnlineMode {
  lock_step,  ///< both on the caller's thread, every update where Trainer::run runs it (tests)
  threads,    ///< the learner on a thread of its own, neither waiting for the other
};

/// \brief Settings of online learning (docs/online.md).
struct OnlineConfig {
  /// Updates per environment step after the seed phase: the synchronous Trainer's 1.
  double update_ratio = 1.0;
  /// Updates between two weight snapshots published to the actor.
  long publish_every = 1;
  /// Transitions the queue holds; when it is full the newest is dropped (counted).
  long queue_capacity = 4096;
  /// Training updates the learner may owe when it falls behind; beyond this they are
  /// forgiven and counted (LearnerReport::missed_updates). 0: no limit.
  long max_update_debt = 1000;
  /// Threads of the actor's planner (the learner runs on the agent's pool).
  int actor_threads = 1;
  /// The time budget of the actor's training plans in milliseconds (PlanOptions::budget:
  /// MPPI stops its iterations before one would end past it; at least one runs), so that
  /// an action is ready within the control period; 0: every iteration.
  double plan_budget_ms = 0.0;

  /// Calls v.field(name, member, help) for each setting (config.toml's [online]).
  template <typename V>
  void visit_fields(V&& v) {
    v.field("update_ratio", update_ratio, "updates per environment step after the seed phase");
    v.field("publish_every", publish_every, "updates between two weight snapshots for the actor");
    v.field("queue_capacity", queue_capacity, "records the queue holds (when full, the newest is dropped)");
    v.field("max_update_debt", max_update_debt, "updates the learner may owe before more are forgiven (0: no limit)");
    v.field("actor_threads", actor_threads, "threads of the actor's planner");
    v.field("plan_budget_ms", plan_budget_ms, "time budget of the actor's training plans in ms (0: none)");
  }

  /// Throws ConfigError naming the first out-of-range value.
  void validate() const {
    if (!(update_ratio > 0.0 && update_ratio <= 1000.0)) throw ConfigError("OnlineConfig: update_ratio must be in (0, 1000]");
    if (publish_every < 1) throw ConfigError("OnlineConfig: publish_every must be at least 1");
    if (queue_capacity < 1) throw ConfigError("OnlineConfig: queue_capacity must be at least 1");
    if (max_update_debt < 0) throw ConfigError("OnlineConfig: max_update_debt must be >= 0");
    if (actor_threads < 1) throw ConfigError("OnlineConfig: actor_threads must be at least 1");
    if (!(plan_budget_ms >= 0.0 && plan_budget_ms <= 1e6)) throw ConfigError("OnlineConfig: plan_budget_ms must be in [0, 1e6]");
  }
};

/// \brief What the learner has done, readable from any thread while it runs.
struct LearnerReport {
  std::atomic<std::int64_t> received{0};          ///< records taken from the queue
  std::atomic<std::int64_t> updates{0};           ///< updates run, pretraining included
  std::atomic<std::int64_t> pretraining_updates{0};  ///< of these, the pretraining's (this learner's)
  std::atomic<std::int64_t> owed{0};              ///< updates due and not yet run
  std::atomic<std::int64_t> missed_updates{0};    ///< updates forgiven beyond max_update_debt
  std::atomic<std::int64_t> cut_episodes{0};      ///< episodes cut at a gap the full queue left
  std::atomic<std::int64_t> skipped_updates{0};   ///< the agent's skipped updates
  std::atomic<std::int64_t> restored_weights{0};  ///< the agent's restores of the last good state
  std::atomic<float> value_scale{1.0f};           ///< the policy loss's running scale
};

/// \brief What an online run did (Trainer::run_online's result, docs/online.md).
struct OnlineSummary {
  long recorded = 0;         ///< steps the actor recorded
  long dropped = 0;          ///< of those, refused by the full queue
  long received = 0;         ///< records the learner took
  long updates = 0;          ///< updates the learner ran, pretraining included
  long pretraining_updates = 0;  ///< of those, the pretraining's
  long training_steps = 0;   ///< steps recorded after the seed phase (they make updates due)
  double seconds = 0;        ///< the run's wall time
  long missed_updates = 0;   ///< updates forgiven beyond max_update_debt
  long owed_updates = 0;     ///< updates due and not run when the run ended
  long cut_episodes = 0;     ///< episodes cut at a gap
  long held_actions = 0;     ///< actions held for a non-finite observation or action
  long snapshots = 0;        ///< weight snapshots the actor took
  double mean_staleness = 0; ///< updates published but not yet acted with, averaged over the acting steps
  long max_staleness = 0;    ///< the most of them at one step

  /// The update-to-data ratio achieved: training updates per step after the seed phase.
  double update_to_data() const noexcept {
    return training_steps > 0 ? static_cast<double>(updates - pretraining_updates) / static_cast<double>(training_steps) : 0.0;
  }
  /// Updates per second of wall time, pretraining included.
  double updates_per_second() const noexcept { return seconds > 0 ? static_cast<double>(updates) / seconds : 0.0; }
};

/// \brief Drives an Agent's learning from the actor's records. Lock-step: call
/// process() after every step the actor records. Threads: run() is the learner thread's
/// loop. The agent belongs to the learner while it exists: nothing else may touch it.
template <Dims D>
class OnlineLearner {
 public:
  using Model = bmpc::Model<D, float>;     ///< the inference model
  using Weights = online::WeightExchange<Model>;   ///< where it publishes
  using Queue = online::TransitionQueue<D>;        ///< where the records come from

  /// Learns with `agent` from `queue`, publishing into `weights` (all not owned).
  OnlineLearner(Agent<D>& agent, Queue& queue, Weights& weights, const OnlineConfig& config)
      : agent_(agent), queue_(queue), weights_(weights), config_((config.validate(), config)) {
    report();
  }

  /// \brief Takes every record the queue holds, one at a time in the synchronous
  /// Trainer's order: the record joins its episode, the updates it makes due run, then
  /// the episode is stored if the record ends it. Returns the records taken.
  long process() {
    long n = 0;
    while (take(true)) ++n;
    return n;
  }

  /// \brief The learner thread's loop until `stop`: it takes records first while the
  /// queue is more than half full (so that the actor loses nothing when updates are
  /// slow) or a requested checkpoint waits for them, writes the checkpoint once every
  /// record pushed before its request is taken, pays the updates owed one at a time, and
  /// otherwise waits for the next record.
  /// An exception ends the loop; rethrow_failure() rethrows it.
  void run(std::stop_token stop) {
    const std::stop_callback wake(stop, [&] { queue_.wake(); });
    try {
      while (!stop.stop_requested()) {
        const std::uint32_t seen = queue_.signals();
        // Records first while the queue is over half full, or a checkpoint waits for them.
        if ((2 * queue_.size() > queue_.capacity() || save_waits()) && take(false)) continue;
        if (save_if_due()) continue;
        if (owed_pretraining_ + owed_training_ > 0) {
          update_once();
          continue;
        }
        if (take(false)) continue;
        queue_.wait(seen);
      }
      while (take(false)) {
      }
      save_if_due();
    } catch (...) {
      std::lock_guard lock(mutex_);
      failure_ = std::current_exception();
      failed_.store(true, std::memory_order_release);
    }
  }

  /// \brief Asks for a checkpoint of `at` at `path` (with policy.bin at `policy`, unless
  /// empty), written with the run's `config` once every record pushed so far is taken;
  /// `threaded`: by the learner thread, between updates; otherwise at once.
  void request_save(const TrainerConfig& config, const RunState& at, std::filesystem::path path,
                    std::filesystem::path policy, bool threaded) {
    {
      std::lock_guard lock(mutex_);
      pending_ = Save{config, at, std::move(path), std::move(policy), queue_.pushed()};
    }
    if (!threaded) {
      save_if_due();
    } else {
      queue_.wake();
    }
  }

  /// The run ends at step count `steps` (the learner thread, if any, has stopped): an
  /// episode whose last record the full queue refused is stored as far as it came
  /// (counted as cut), and the steps of refused records at the end are scheduled (their
  /// updates stay owed).
  void finish(std::int64_t steps) {
    while (take(true)) {
    }
    if (recording_) cut();
    if (scheduled_ >= 0 && steps > scheduled_) schedule(steps - 1);
    report();
  }

  /// Whether the learner thread ended with an exception.
  bool failed() const noexcept { return failed_.load(std::memory_order_acquire); }
  /// Rethrows the exception that ended the learner thread, if any.
  void rethrow_failure() {
    if (!failed()) return;
    std::lock_guard lock(mutex_);
    std::rethrow_exception(failure_);
  }

  /// The sums of the updates since the last call (any thread).
  EpisodeStats take_stats() {
    std::lock_guard lock(stats_mutex_);
    return std::exchange(stats_, EpisodeStats{});
  }

  /// What the learner has done (any thread).
  const LearnerReport& report_view() const noexcept { return report_; }

 private:
  struct Save {
    TrainerConfig config;
    RunState at;
    std::filesystem::path path, policy;
    std::uint64_t after;  // records pushed before the request
  };

  // Takes one record (false: the queue is empty); runs its updates now when `update`.
  bool take(bool update) {
    if (!queue_.try_pop(record_)) return false;
    report_.received.fetch_add(1, std::memory_order_relaxed);
    if (record_.mark == online::Mark::drop) {
      if (recording_ && record_.episode != episode_) cut();  // the episode before lost its end
      end_episode(false);
      return true;
    }
    if (!(recording_ && record_.episode == episode_ && record_.t == next_t_)) {
      // A new episode, or a gap the full queue left: what came before is cut there, and
      // the record starts a new episode (or part of one) at its s_t.
      if (recording_) cut();
      episode_ = record_.episode;
      recording_ = true;
      episode_data_.begin(record_.obs);
    }
    if (record_.mark != online::Mark::abort) {
      episode_data_.append(record_.next, record_.action, record_.reward, record_.mean, record_.std, record_.value,
                           record_.terminated);
    }
    next_t_ = record_.t + 1;
    schedule(record_.step);  // and the steps of the records the full queue refused
    if (update) {
      while (owed_pretraining_ + owed_training_ > 0) update_once();
    }
    if (record_.mark == online::Mark::abort) end_episode(false);
    else if (record_.mark == online::Mark::last) end_episode(true);
    report();
    return true;
  }

  // The updates the steps up to `step` make due, each once.
  void schedule(std::int64_t step) {
    if (scheduled_ < 0) {  // the run's first record (a resumed run's too)
      scheduled_ = step;
      // The pretraining is the agent's first seed_steps updates: a run stopped during it
      // resumes owing the rest.
      const long seed_steps = agent_.config().seed_steps;
      if (step > seed_steps && agent_.total_updates() < seed_steps) owed_pretraining_ += seed_steps - agent_.total_updates();
    }
    for (; scheduled_ <= step; ++scheduled_) schedule_one(scheduled_);
  }

  // The updates step `step` makes due: the whole pretraining at the seed phase's last
  // step, then update_ratio per step (the synchronous Trainer's schedule at ratio 1).
  void schedule_one(std::int64_t step) {
    const long seed_steps = agent_.config().seed_steps;
    if (step == seed_steps) {
      if (agent_.buffer().num_episodes() == 0) {
        throw Error("online learner: the seed phase (" + std::to_string(seed_steps) +
                    " steps) ended before the first episode finished; raise seed_steps");
      }
      owed_pretraining_ += seed_steps;
    } else if (step > seed_steps) {
      credit_ += config_.update_ratio;
      while (credit_ >= 1.0) {
        credit_ -= 1.0;
        if (owed_training_ < config_.max_update_debt || config_.max_update_debt == 0) ++owed_training_;
        else report_.missed_updates.fetch_add(1, std::memory_order_relaxed);
      }
    }
  }

  void update_once() {
    const bool pretrain = owed_pretraining_ > 0;
    const UpdateInfo<float> info = agent_.update(pretrain ? UpdatePhase::pretraining : UpdatePhase::training);
    if (pretrain) {
      --owed_pretraining_;
      report_.pretraining_updates.fetch_add(1, std::memory_order_relaxed);
    } else {
      --owed_training_;
    }
    {
      std::lock_guard lock(stats_mutex_);
      stats_.add(info);
    }
    if (++since_publish_ >= config_.publish_every) publish();
    report();
  }

  void publish() {
    since_publish_ = 0;
    weights_.publish(agent_.model(), agent_.total_updates());
  }

  // The episode recorded so far is stored (a step of it was lost: its end is cut there).
  void cut() {
    report_.cut_episodes.fetch_add(1, std::memory_order_relaxed);
    if (episode_data_.records() >= 2) end_episode(true);
    recording_ = false;
  }

  // The episode ends, stored (`keep`) or dropped; then the weights are checked, as at the
  // agent's own episode ends, and restored ones are published.
  void end_episode(bool keep) {
    const long restored = agent_.restored_weights();
    if (keep && recording_) agent_.observe(episode_data_);
    else agent_.check_weights();
    recording_ = false;
    if (agent_.restored_weights() != restored) publish();
  }

  // Whether a requested checkpoint waits for records pushed before its request.
  bool save_waits() {
    std::lock_guard lock(mutex_);
    return pending_ && queue_.popped() < pending_->after;
  }

  // Writes the pending checkpoint if every record pushed before its request is taken.
  bool save_if_due() {
    std::optional<Save> save;
    {
      std::lock_guard lock(mutex_);
      if (!pending_ || queue_.popped() < pending_->after) return false;
      save = pending_;
    }
    save_training_checkpoint(agent_, save->config, save->at, save->path);
    if (!save->policy.empty()) export_policy(agent_, save->policy);
    std::lock_guard lock(mutex_);
    pending_.reset();
    return true;
  }

  void report() {
    report_.updates.store(agent_.total_updates(), std::memory_order_relaxed);
    report_.owed.store(owed_pretraining_ + owed_training_, std::memory_order_relaxed);
    report_.skipped_updates.store(agent_.skipped_updates(), std::memory_order_relaxed);
    report_.restored_weights.store(agent_.restored_weights(), std::memory_order_relaxed);
    report_.value_scale.store(agent_.learner().scale().value(), std::memory_order_relaxed);
  }

  Agent<D>& agent_;
  Queue& queue_;
  Weights& weights_;
  OnlineConfig config_;
  online::Transition<D> record_;
  typename Agent<D>::Episode episode_data_;
  std::uint64_t episode_ = 0;
  std::int64_t next_t_ = 0;
  std::int64_t scheduled_ = -1;  // the next step to schedule; -1 before the first record
  bool recording_ = false;
  long owed_pretraining_ = 0, owed_training_ = 0, since_publish_ = 0;
  double credit_ = 0.0;
  LearnerReport report_;
  std::mutex stats_mutex_;
  EpisodeStats stats_;
  std::mutex mutex_;  // pending_ and failure_
  std::optional<Save> pending_;
  std::exception_ptr failure_;
  std::atomic<bool> failed_{false};
};

}  // namespace bmpc
