#pragma once
/// \file
/// \brief The online training loop (docs/algorithm.md §6), generic over the environment:
/// seed phase, pretraining, one update per step, the episode length as a time limit,
/// periodic evaluation of the MPC and the network policy, checkpoints (with an exported
/// policy beside each) and resume; metrics.csv and the added observers (the progress
/// line, a stop flag, an application's own) see the run through TrainerObserver. The same
/// loop runs online (run_online): an Actor acts while an OnlineLearner learns beside it.

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <limits>
#include <optional>
#include <span>
#include <stop_token>
#include <thread>
#include <string>
#include <utility>
#include <vector>

#include "bmpc/agent/actor.hpp"
#include "bmpc/agent/agent.hpp"
#include "bmpc/agent/checkpoint.hpp"
#include "bmpc/agent/distributed_run.hpp"
#include "bmpc/agent/evaluation.hpp"
#include "bmpc/agent/metrics.hpp"
#include "bmpc/agent/observer.hpp"
#include "bmpc/agent/online_learner.hpp"
#include "bmpc/agent/rollout.hpp"
#include "bmpc/agent/trainer_config.hpp"
#include "bmpc/core/error.hpp"
#include "bmpc/env/environment.hpp"
#include "bmpc/io/checkpoint.hpp"
#include "bmpc/io/config_text.hpp"
#include "bmpc/io/file.hpp"
#include "bmpc/io/state.hpp"

namespace bmpc {

/// \brief Trains an Agent online on an environment, in one process or, given a
/// DistributedRun, across several (docs/distributed.md). Class template argument
/// deduction takes both parameters from the constructor's:
/// `bmpc::Trainer trainer(agent, env, env, run);`.
/// \tparam Env the environment type (see docs/environment.md)
/// \tparam D   the agent's sizes
template <typename Env, Dims D>
class Trainer {
  static_assert(check_environment<Env>());
  static_assert(!HasObservationSize<Env> || Env::obs_dim == D.obs,
                "bmpc::Trainer: the environment's obs_dim differs from the agent's Dims::obs");
  static_assert(!HasActionSize<Env> || Env::action_dim == D.action,
                "bmpc::Trainer: the environment's action_dim differs from the agent's Dims::action");

 public:
  using AgentType = Agent<D>;  ///< the agent trained

  /// `train_env` and `eval_env` may be the same object.
  Trainer(AgentType& agent, Env& train_env, Env& eval_env, const TrainerConfig& config)
      : Trainer(agent, train_env, eval_env, config, nullptr) {}

  /// Trains on the processes of `group` (not owned; e.g. a DistributedRun of the agent).
  Trainer(AgentType& agent, Env& train_env, Env& eval_env, const TrainerConfig& config, RunGroup<D>& group)
      : Trainer(agent, train_env, eval_env, config, &group) {}

  /// Where the run stands.
  const RunState& state() const noexcept { return state_; }
  /// Return of each training episode this Trainer ran, in order.
  const std::vector<double>& train_returns() const noexcept { return train_returns_; }
  /// Latest evaluation of the network policy (`p` = network) or of the MPC (otherwise).
  const EvalResult& last_eval(ActingPolicy p) const noexcept {
    return p == ActingPolicy::network ? last_policy_eval_ : last_mpc_eval_;
  }
  /// output_dir / "checkpoint.bin".
  std::filesystem::path checkpoint_path() const { return config_.output_dir / "checkpoint.bin"; }
  /// output_dir / "metrics.csv".
  std::filesystem::path metrics_path() const { return config_.output_dir / "metrics.csv"; }
  /// output_dir / "policy.bin": the exported model beside the checkpoint.
  std::filesystem::path policy_path() const { return config_.output_dir / "policy.bin"; }
  /// output_dir / "config.toml": the run's effective configuration, written when it starts.
  std::filesystem::path config_path() const { return config_.output_dir / "config.toml"; }

  /// The run's effective configuration as TOML: the agent's under [agent], the
  /// trainer's under [trainer] (the settings of one process excluded) and, while
  /// run_online runs, its settings under [online].
  std::string config_text() const {
    std::string text = "# The effective configuration of this run.\n[agent]\n" + io::config_to_text(agent_.config()) +
                       "\n[trainer]\n" + io::config_to_text(config_);
    if (online_ != nullptr) text += "\n[online]\n" + io::config_to_text(online_->config);
    return text;
  }

  /// Adds an observer (not owned; it must outlive the run), e.g. a ProgressLine or a
  /// StopFlag. Observers see every report after metrics.csv, in the order they were added.
  void add_observer(TrainerObserver& observer) { observers_.push_back(&observer); }

  /// Continues from a checkpoint written by an earlier run: the agent's sections and
  /// this trainer's position are validated first, then applied (a file that fails
  /// validation changes nothing and throws CheckpointError).
  ///
  /// A checkpoint written by as many processes as this run has; another count is
  /// refused. Across processes each rank resumes from its own checkpoint of the same run
  /// (DistributedRun::checkpoint_to_resume).
  void resume(const std::filesystem::path& checkpoint) {
    const std::filesystem::path file = group_.checkpoint_to_resume(checkpoint);
    const RunState at = load_training_checkpoint(agent_, file);
    if (at.ranks != group_.ranks()) {
      throw CheckpointError(file.string() + ": it was written by a run of " + std::to_string(at.ranks) +
                            " process(es); resume it with as many, not " + std::to_string(group_.ranks()));
    }
    state_ = at;
    last_checkpoint_ = state_.step;
    group_.resumed(agent_);
  }

  /// Writes the checkpoint (the agent's sections, this trainer's settings and position,
  /// with metrics.csv's size to trim it to on resume) and, with export_policy, the
  /// exported model; both atomically and durably.
  void save() {
    make_output_dir();
    if (metrics_.is_open()) state_.metrics_bytes = metrics_.bytes();
    state_.ranks = group_.ranks();
    if (online_ != nullptr) {  // the learner writes it, once it has every record before now
      online_->learner.request_save(config_, state_, checkpoint_path(),
                                    config_.export_policy ? policy_path() : std::filesystem::path(), online_->thread != nullptr);
    } else {
      if (agent_.weights_finite()) group_.before_save(checkpoint_path());
      save_training_checkpoint(agent_, config_, state_, checkpoint_path());
      if (config_.export_policy) export_policy(agent_, policy_path());
    }
    last_checkpoint_ = state_.step;
    notify([&](TrainerObserver& o) { o.on_checkpoint(info(), checkpoint_path()); });
  }

  /// Runs until total_steps (or stop_at, or a stop request), whole episodes at a time. A run resumed from
  /// its final checkpoint has nothing left to do.
  void run() {
    if (state_.step >= config_.total_steps) return;
    start_ = Clock::now();
    start_step_ = state_.step;
    if (!config_.output_dir.empty() && !metrics_.is_open()) {
      make_output_dir();
      io::write_file_atomically(config_path(), "Trainer", config_text());
      metrics_.open(metrics_path(), state_, config_.timing_columns);
    }
    notify([&](TrainerObserver& o) { o.on_run_begin(info()); });
    const long seed_steps = agent_.config().seed_steps;
    while (state_.step < config_.total_steps && !stopping()) {
      if (state_.step >= state_.next_eval) {
        evaluate_all();
        if (stopping()) break;  // requested during the evaluation: stop before the next episode
      }
      run_episode(seed_steps);
      // The last episode's checkpoint is the final one, written after the final evaluation.
      if (config_.checkpoint_every > 0 && !config_.output_dir.empty() && state_.step < config_.total_steps &&
          state_.step / config_.checkpoint_every != last_checkpoint_ / config_.checkpoint_every) {
        save();
      }
    }
    if (state_.step >= config_.total_steps) evaluate_all();
    if (online_ != nullptr) finish_online();
    if (!config_.output_dir.empty()) save();
    notify([&](TrainerObserver& o) { o.on_run_end(info()); });
  }

  /// \brief Runs as run() does with the online parts (docs/online.md): an Actor acts
  /// with a weight snapshot and records every step into a queue, and an OnlineLearner
  /// takes the records into the replay buffer, updates and publishes new weights.
  /// OnlineMode::lock_step drives both on this thread with every update where run()
  /// runs it: the same run, metrics and checkpoints to the byte. OnlineMode::threads runs
  /// the learner on a thread of its own (on the agent's pool) while the actor acts here
  /// (on a pool of `online.actor_threads`), neither waiting for the other; evaluations
  /// use the actor's snapshot, checkpoints are written by the learner, and observers'
  /// on_update is not called. A stop request (an observer's should_stop, as a StopFlag's)
  /// ends the episode at the step in progress, as on a robot: no action follows the
  /// control period it came in; the learner then finishes its update and the final
  /// checkpoint is written. One process only. Returns what the parts did.
  OnlineSummary run_online(const OnlineConfig& online, OnlineMode mode) {
    online.validate();
    if (group_.ranks() > 1) throw ConfigError("Trainer::run_online: online learning runs on one process");
    if (state_.step >= config_.total_steps) return {};
    const long updates_before = agent_.total_updates();
    const bool threads = mode == OnlineMode::threads;
    online::TransitionQueue<D> queue(static_cast<std::size_t>(online.queue_capacity));
    online::WeightExchange<typename AgentType::Model> weights(agent_.model());
    std::optional<ThreadPool> actor_pool;
    std::optional<Actor<D>> actor;
    if (threads) {
      actor_pool.emplace(online.actor_threads);
      actor.emplace(agent_, weights, queue, *actor_pool);
    } else {
      actor.emplace(agent_, weights, queue, SharePlanner{});
    }
    OnlineLearner<D> learner(agent_, queue, weights, online);
    std::jthread thread;
    const auto budget = std::chrono::duration_cast<std::chrono::nanoseconds>(
        std::chrono::duration<double, std::milli>(online.plan_budget_ms));
    Online parts{online, budget, *actor, learner, queue, threads ? &thread : nullptr, {}};
    online_ = &parts;
    const auto began = Clock::now();
    if (threads) thread = std::jthread([&](std::stop_token stop) { learner.run(stop); });
    try {
      run();
    } catch (...) {
      online_ = nullptr;
      throw;  // the thread stops and joins as it goes out of scope
    }
    online_ = nullptr;
    OnlineSummary& out = parts.summary;
    const LearnerReport& r = learner.report_view();
    out.dropped = static_cast<long>(queue.dropped());
    out.received = static_cast<long>(r.received.load());
    out.seconds = std::chrono::duration<double>(Clock::now() - began).count();
    out.updates = static_cast<long>(r.updates.load()) - updates_before;
    out.pretraining_updates = static_cast<long>(r.pretraining_updates.load());
    out.missed_updates = static_cast<long>(r.missed_updates.load());
    out.owed_updates = static_cast<long>(r.owed.load());
    out.cut_episodes = static_cast<long>(r.cut_episodes.load());
    out.held_actions = actor->held_actions();
    out.snapshots = actor->snapshots();
    if (out.recorded > 0) out.mean_staleness /= static_cast<double>(out.recorded);
    return out;
  }

  /// Mean return of eval_episodes evaluation episodes (evaluate_episode: no
  /// exploration, not stored). Episodes with a non-finite observation, reward or action
  /// are dropped (counted) and not averaged. Observers see every step
  /// (TrainerObserver::on_eval_step). Across processes the ranks split the episodes and
  /// every rank gets every return (DistributedRun), so that all report the same result.
  EvalResult evaluate(ActingPolicy policy) {
    // Each episode's return and whether it counted, by episode.
    std::vector<double> shared(2 * static_cast<std::size_t>(config_.eval_episodes), 0.0);
    for (int e = 0; e < config_.eval_episodes; ++e) {
      if (!group_.runs_eval_episode(e)) continue;
      const auto seed = eval_seed(static_cast<std::uint64_t>(state_.evaluations), static_cast<std::uint64_t>(e));
      const auto on_step = [&](const auto& s) {
        const EvalStep at{.policy = policy, .episode = e, .step = s.steps, .last = s.last};
        notify([&](TrainerObserver& o) { o.on_eval_step(info(), at); });
      };
      const long length = agent_.config().episode_length;
      const EpisodeOutcome out = online_ != nullptr
                                     ? evaluate_episode(online_->actor, length, eval_env_, policy, seed, on_step)
                                     : evaluate_episode(agent_, length, eval_env_, policy, seed, on_step);
      if (out.bad != nullptr) {
        drop_episode(out.bad, state_.step, false, nullptr);
        continue;
      }
      state_.dropped_in_a_row = 0;
      shared[2 * static_cast<std::size_t>(e)] = out.total;
      shared[2 * static_cast<std::size_t>(e) + 1] = 1.0;
    }
    group_.share_eval(shared);
    std::vector<double> returns;
    for (std::size_t e = 0; e < shared.size(); e += 2) {
      if (shared[e + 1] != 0.0) returns.push_back(shared[e]);
    }
    return EvalResult::of(returns);
  }

 private:
  Trainer(AgentType& agent, Env& train_env, Env& eval_env, const TrainerConfig& config, RunGroup<D>* group)
      : agent_(agent),
        env_(train_env),
        eval_env_(eval_env),
        config_((config.validate(), config)),
        group_(group != nullptr ? *group : one_process_) {}

  using Clock = std::chrono::steady_clock;

  // Whether the run stops at this episode end (stop_at reached or an observer asks, as a
  // StopFlag does), as the processes agree.
  bool stopping() {
    const bool at = config_.stop_at >= 0 && state_.step >= config_.stop_at;
    return group_.agree_stop(asked_to_stop() || at);
  }

  // Whether an observer asks the run to stop (every observer is asked).
  bool asked_to_stop() {
    bool stop = false;
    const RunInfo now = info();
    for (TrainerObserver* o : observers_) stop = o->should_stop(now) || stop;
    return stop;
  }

  // What every report carries.
  RunInfo info() const {
    RunInfo out{.state = state_,
                .config = config_,
                .wall_seconds = std::chrono::duration<double>(Clock::now() - start_).count(),
                .start_step = start_step_,
                .seed_steps = agent_.config().seed_steps};
    if (online_ != nullptr) {  // the agent is the learner's: its counters come from its report
      const LearnerReport& r = online_->learner.report_view();
      out.skipped_updates = static_cast<long>(r.skipped_updates.load(std::memory_order_relaxed));
      out.restored_weights = static_cast<long>(r.restored_weights.load(std::memory_order_relaxed));
      out.value_scale = r.value_scale.load(std::memory_order_relaxed);
      out.online = OnlineProgress{.updates = static_cast<long>(r.updates.load(std::memory_order_relaxed)),
                                  .owed_updates = static_cast<long>(r.owed.load(std::memory_order_relaxed)),
                                  .missed_updates = static_cast<long>(r.missed_updates.load(std::memory_order_relaxed)),
                                  .dropped = static_cast<long>(online_->queue.dropped())};
    } else {
      out.skipped_updates = agent_.skipped_updates();
      out.restored_weights = agent_.restored_weights();
      out.value_scale = agent_.learner().scale().value();
    }
    return out;
  }

  // Calls `f` on metrics.csv and the added observers, in that order.
  template <typename F>
  void notify(F&& f) {
    if (metrics_.is_open()) f(static_cast<TrainerObserver&>(metrics_));
    for (TrainerObserver* o : observers_) f(*o);
  }

  // Counts an episode dropped for a non-finite `what` at `step` (training episodes,
  // with their `stats`, are reported to the observers); too many in a row stop the run.
  void drop_episode(const char* what, long step, bool training, const EpisodeStats* stats) {
    if (training) group_.dropping_episode(what, step);
    ++state_.dropped_episodes;
    ++state_.dropped_in_a_row;
    if (training) {
      ++state_.episode;
      if (online_ == nullptr) agent_.check_weights();  // online: the learner does, at the dropped record
      const EpisodeReport report{.episode_return = 0, .dropped = what, .stats = *stats};
      notify([&](TrainerObserver& o) { o.on_episode_end(info(), report); });
    }
    if (state_.dropped_in_a_row >= config_.max_dropped_in_a_row) {
      throw NumericError("Trainer: the environment returned a non-finite " + std::string(what) + " at step " +
                         std::to_string(step) + (training ? " (training), " : " (evaluation), ") + std::to_string(state_.dropped_in_a_row) +
                         " episodes in a row; " + std::to_string(state_.dropped_episodes) + " dropped in all");
    }
  }

  // One training episode through run_episode: random actions in the seed phase, then
  // the planner; each step is observed by the agent (unless not finite) and followed by
  // its update (the whole pretraining at the seed phase's last step). Online the actor
  // acts and records, and the learner (at once in lock-step) observes and updates.
  void run_episode(long seed_steps) {
    using Action = typename AgentType::Action;
    EpisodeStats stats;
    const std::int64_t start = state_.step;
    const auto act = [&](const typename AgentType::Obs& obs, bool first) -> const Action* {
      const bool random = state_.step <= seed_steps;
      ActOptions options{.policy = random ? ActingPolicy::random : ActingPolicy::planner, .first_step = first};
      if (online_ != nullptr) options.budget = online_->plan_budget;
      const auto t0 = Clock::now();
      const Action* action = nullptr;
      if (online_ != nullptr) {
        action = &online_->actor.act(obs, options).action;
      } else if (const auto* d = try_act(agent_, obs, options)) {
        action = &d->action;
      }
      if (action != nullptr && !random) {
        stats.plan_seconds += std::chrono::duration<double>(Clock::now() - t0).count();
        ++stats.plans;
      }
      return action;
    };
    const auto on_step = [&](const auto& s) {
      if (s.result == nullptr) {
        if (s.steps == 0 && s.bad == nullptr) begin_episode(s.observation);
        if (s.steps == 0 && s.bad != nullptr && online_ != nullptr) {
          online_->actor.drop_episode();
          if (online_->thread == nullptr) online_->learner.process();
        }
        return;
      }
      const auto& res = *s.result;
      if (res.terminated && !agent_.config().model.episodic) {
        throw ConfigError("Trainer: the environment ended an episode in a terminal state at step " +
                          std::to_string(state_.step) +
                          ", but the model is not episodic: set ModelConfig::episodic (bmpc-train --episodic) so "
                          "that the value does not bootstrap through terminations");
      }
      if (online_ != nullptr) {
        online_->actor.observe(res.observation, static_cast<float>(res.reward), res.terminated, s.last);
        OnlineSummary& sum = online_->summary;
        const long stale = online_->actor.staleness();
        ++sum.recorded;
        if (state_.step > seed_steps) ++sum.training_steps;
        sum.mean_staleness += static_cast<double>(stale);  // a sum until the run ends
        sum.max_staleness = std::max(sum.max_staleness, stale);
        if (online_->thread == nullptr) online_->learner.process();
        else if (online_->learner.failed()) online_->learner.rethrow_failure();
      } else {
        // A non-finite result is not stored; the step and its update still count.
        if (s.bad == nullptr) agent_.observe(res.observation, static_cast<float>(res.reward), res.terminated);
        if (state_.step == seed_steps) {
          if (agent_.buffer().num_episodes() == 0) {
            throw Error("Trainer: the seed phase (" + std::to_string(seed_steps) +
                        " steps) ended before the first episode finished; raise seed_steps");
          }
          for (long i = 0; i < seed_steps; ++i) update(UpdatePhase::pretraining, stats);
        } else if (state_.step > seed_steps) {
          update(UpdatePhase::training, stats);
        }
      }
      ++state_.step;
      if (s.bad == nullptr) notify([&](TrainerObserver& o) { o.on_step(info()); });
    };
    // Online, as on a robot, a stop request ends the episode at the step in progress; the
    // synchronous trainer stops at the episode's end.
    const auto stop_now = [&] { return online_ != nullptr && asked_to_stop(); };
    const EpisodeOutcome out = bmpc::run_episode(env_, config_.env_seed + static_cast<std::uint64_t>(state_.episode),
                                                 agent_.config().episode_length, act, on_step, stop_now);
    if (online_ != nullptr) {  // the losses are the learner's, the plans the actor's
      EpisodeStats learned = online_->learner.take_stats();
      learned.plan_seconds = stats.plan_seconds;
      learned.plans = stats.plans;
      stats = learned;
    }
    if (out.bad != nullptr) return drop_episode(out.bad, start + out.bad_at, true, &stats);
    group_.episode_ended(out.steps, agent_.config().episode_length);
    if (online_ == nullptr) agent_.end_episode();  // online: the learner stores it at its last record
    state_.dropped_in_a_row = 0;
    ++state_.episode;
    train_returns_.push_back(out.total);
    const EpisodeReport report{.episode_return = out.total, .dropped = nullptr, .stats = stats};
    notify([&](TrainerObserver& o) { o.on_episode_end(info(), report); });
  }

  // The run ends: the learner thread takes the records left and stops, so that the final
  // checkpoint is written on this thread with every update the learner ran.
  void finish_online() {
    if (online_->thread != nullptr) {
      online_->thread->request_stop();
      online_->thread->join();
      online_->thread = nullptr;
      online_->learner.rethrow_failure();
    }
    online_->learner.finish(state_.step);
  }

  void begin_episode(const typename AgentType::Obs& first) {
    if (online_ != nullptr) online_->actor.begin_episode(first, state_.step);
    else agent_.begin_episode(first);
  }

  void update(UpdatePhase phase, EpisodeStats& stats) {
    const UpdateInfo<float> result = agent_.update(phase);
    group_.updated(agent_);
    stats.add(result);
    if (!observers_.empty()) notify([&](TrainerObserver& o) { o.on_update(info(), result); });
  }

  void evaluate_all() {
    if (config_.eval_episodes > 0) {
      last_mpc_eval_ = evaluate(ActingPolicy::planner);
      if (config_.eval_network_policy) last_policy_eval_ = evaluate(ActingPolicy::network);
      const EvalReport report{.mpc = last_mpc_eval_, .network = config_.eval_network_policy ? &last_policy_eval_ : nullptr};
      notify([&](TrainerObserver& o) { o.on_evaluation(info(), report); });
    }
    ++state_.evaluations;
    state_.next_eval = (state_.step / config_.eval_every + 1) * config_.eval_every;
  }

  void make_output_dir() const {
    std::error_code ec;
    std::filesystem::create_directories(config_.output_dir, ec);
    if (ec) throw Error("Trainer: cannot create the output folder " + config_.output_dir.string() + ": " + ec.message());
  }

  AgentType& agent_;
  Env& env_;
  Env& eval_env_;
  TrainerConfig config_;
  RunState state_;
  RunGroup<D> one_process_;  // when no group is given
  RunGroup<D>& group_;
  std::vector<double> train_returns_;
  EvalResult last_mpc_eval_, last_policy_eval_;
  MetricsCsv metrics_;
  std::vector<TrainerObserver*> observers_;
  // The online parts while run_online runs.
  struct Online {
    const OnlineConfig& config;
    std::chrono::nanoseconds plan_budget;  // of the actor's training plans
    Actor<D>& actor;
    OnlineLearner<D>& learner;
    const online::TransitionQueue<D>& queue;
    std::jthread* thread;  // the learner's, until it stops; nullptr in lock-step
    OnlineSummary summary;
  };
  Online* online_ = nullptr;
  Clock::time_point start_ = Clock::now();
  std::int64_t start_step_ = 0;
  long last_checkpoint_ = 0;
};

}  // namespace bmpc
