#pragma once
/// \file
/// \brief The online training loop (docs/algorithm.md §6), generic over the environment:
/// seed phase, pretraining, one update per step, the episode length as a time limit,
/// periodic evaluation of the MPC and the network policy, checkpoints (with an exported
/// policy beside each) and resume; metrics.csv, the progress line and an application's
/// own observers see the run through TrainerObserver.

#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <limits>
#include <optional>
#include <span>
#include <string>
#include <utility>
#include <vector>

#include "bmpc/agent/agent.hpp"
#include "bmpc/agent/checkpoint.hpp"
#include "bmpc/agent/metrics.hpp"
#include "bmpc/agent/observer.hpp"
#include "bmpc/agent/progress.hpp"
#include "bmpc/agent/trainer_config.hpp"
#include "bmpc/core/error.hpp"
#include "bmpc/env/environment.hpp"
#include "bmpc/io/checkpoint.hpp"
#include "bmpc/io/config_text.hpp"
#include "bmpc/io/file.hpp"
#include "bmpc/io/state.hpp"

namespace bmpc {

/// \brief Writes a training checkpoint atomically and durably: the agent's sections
/// (with the replay buffer when `config.checkpoint_buffer`), the trainer's settings
/// ("config.trainer") and its position `at`. Throws NumericError when the weights are
/// not finite, leaving the file as it was.
template <Dims D>
void save_training_checkpoint(const Agent<D>& agent, const TrainerConfig& config, const RunState& at,
                              const std::filesystem::path& path) {
  if (!agent.weights_finite()) {
    throw NumericError("save_checkpoint: the weights are not finite; " + path.string() + " is left as it was");
  }
  io::CheckpointWriter out(io::FileHeader::of(io::FileKind::checkpoint, D, sizeof(float)));
  agent.write_sections(out, config.checkpoint_buffer);
  out.add_text("config.trainer", io::config_to_text(config));
  io::write_state(out, at);
  out.save(path);
}

/// \brief Loads a training checkpoint into `agent` and returns the trainer's position:
/// the agent's sections and the position are validated first, then applied (a file
/// that fails validation changes nothing and throws CheckpointError naming the file
/// and the reason).
template <Dims D>
RunState load_training_checkpoint(Agent<D>& agent, const io::CheckpointReader& in) {
  in.require_kind(io::FileKind::checkpoint);
  auto staged = agent.check_sections(in);
  RunState at;
  io::check_state(in, at);
  agent.apply_sections(in, std::move(staged));
  io::read_state(in, at);
  return at;
}

/// Loads the training checkpoint at `path` (see the overload above).
template <Dims D>
RunState load_training_checkpoint(Agent<D>& agent, const std::filesystem::path& path) {
  return load_training_checkpoint(agent, io::CheckpointReader(path));
}

/// The trainer's position a training checkpoint records, validated; throws
/// CheckpointError when it is missing or malformed.
inline RunState read_run_state(const io::CheckpointReader& in) {
  in.require_kind(io::FileKind::checkpoint);
  RunState at;
  io::check_state(in, at);
  io::read_state(in, at);
  return at;
}

/// The settings a training checkpoint records ("config.trainer"); throws CheckpointError
/// when they are missing or malformed.
inline TrainerConfig read_trainer_config(const io::CheckpointReader& in) {
  TrainerConfig config;
  try {
    io::config_from_text(in.section("config.trainer"), config, "section 'config.trainer'");
  } catch (const ConfigError& e) {
    in.fail(e.what());
  }
  return config;
}

/// \brief Trains an Agent online on an environment. Class template argument deduction
/// takes both parameters from the constructor's: `bmpc::Trainer trainer(agent, env, env, run);`.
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
      : agent_(agent), env_(train_env), eval_env_(eval_env), config_((config.validate(), config)) {}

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
  /// trainer's under [trainer] (the output folder and display settings excluded).
  std::string config_text() const {
    return "# The effective configuration of this run.\n[agent]\n" + io::config_to_text(agent_.config()) +
           "\n[trainer]\n" + io::config_to_text(config_);
  }

  /// Adds an observer (not owned; it must outlive the run). Observers see every report
  /// after metrics.csv and the progress line, in the order they were added.
  void add_observer(TrainerObserver& observer) { observers_.push_back(&observer); }

  /// Continues from a checkpoint written by an earlier run: the agent's sections and
  /// this trainer's position are validated first, then applied (a file that fails
  /// validation changes nothing and throws CheckpointError).
  ///
  /// Across processes each rank resumes from its own checkpoint of the same run, written
  /// with as many ranks; another count is refused. A rank killed while the ranks were
  /// saving can leave the others one checkpoint ahead, so each rank also keeps its
  /// previous checkpoint (previous_checkpoint_path) and all resume from the newest step
  /// that every rank has.
  void resume(const std::filesystem::path& checkpoint) {
    const std::filesystem::path file = comm().size() > 1 ? agreed_checkpoint(checkpoint) : checkpoint;
    const RunState at = load_training_checkpoint(agent_, file);
    if (at.ranks != comm().size()) {
      throw CheckpointError(file.string() + ": it was written by a run of " + std::to_string(at.ranks) +
                            " process(es); resume it with as many, not " + std::to_string(comm().size()));
    }
    state_ = at;
    last_checkpoint_ = state_.step;
    agent_.check_same_weights();
  }

  /// The checkpoint kept from before the latest save across processes:
  /// `checkpoint.bin` -> `checkpoint.previous.bin`, in the same folder.
  static std::filesystem::path previous_checkpoint_path(const std::filesystem::path& checkpoint) {
    return checkpoint.parent_path() / (checkpoint.stem().string() + ".previous" + checkpoint.extension().string());
  }

  /// Writes the checkpoint (the agent's sections, this trainer's settings and position,
  /// with metrics.csv's size to trim it to on resume) and, with export_policy, the
  /// exported model; both atomically and durably.
  void save() {
    if (!agent_.weights_finite()) {
      throw NumericError("Trainer: the weights are not finite; " + checkpoint_path().string() + " is left as it was");
    }
    make_output_dir();
    if (metrics_.is_open()) state_.metrics_bytes = metrics_.bytes();
    state_.ranks = comm().size();
    if (comm().size() > 1 && std::filesystem::exists(checkpoint_path())) {
      io::keep_file_as(checkpoint_path(), previous_checkpoint_path(checkpoint_path()), "Trainer");
    }
    save_training_checkpoint(agent_, config_, state_, checkpoint_path());
    if (config_.export_policy) export_policy(agent_, policy_path());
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
    if (config_.progress != nullptr && !progress_) {
      progress_.emplace(config_.progress, config_.progress_is_terminal, config_.progress_interval,
                        agent_.config().seed_steps);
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
    if (!config_.output_dir.empty()) save();
    notify([&](TrainerObserver& o) { o.on_run_end(info()); });
  }

  /// Mean return of eval_episodes evaluation episodes (no exploration, not stored).
  /// Episodes with a non-finite observation or reward are dropped (counted) and not
  /// averaged. Observers see every step (TrainerObserver::on_eval_step).
  ///
  /// Across processes the ranks split the episodes (rank r runs episodes r, r + N, …)
  /// and every rank gets every return, so that all of them report the same result.
  EvalResult evaluate(ActingPolicy policy) {
    std::vector<double> returns;
    const int ranks = comm().size();
    // Across processes: each episode's return and whether it counted, by episode.
    std::vector<double> shared(ranks > 1 ? 2 * static_cast<std::size_t>(config_.eval_episodes) : 0, 0.0);
    for (int e = 0; e < config_.eval_episodes; ++e) {
      if (e % ranks != comm().rank()) continue;
      const std::uint64_t seed = 1'000'000'007ull + static_cast<std::uint64_t>(state_.evaluations) * 1000 + e;
      auto obs = eval_env_.reset(seed);
      const char* bad = obs.allFinite() ? nullptr : "observation (at reset)";
      double total = 0;
      long steps = 0;
      bool done = false;
      EvalStep at{.policy = policy, .episode = e, .step = 0, .last = bad != nullptr};
      notify([&](TrainerObserver& o) { o.on_eval_step(info(), at); });
      for (bool first = true; bad == nullptr && !done; first = false) {
        const auto* d = decide(obs, {.policy = policy, .first_step = first, .noise = Noise::none});
        if (d == nullptr) {
          bad = "action (for a finite observation)";
        } else {
          const auto res = eval_env_.step(d->action);
          ++steps;
          if ((bad = non_finite(res)) == nullptr) {
            total += res.reward;
            obs = res.observation;
            done = res.terminated || res.truncated || steps >= agent_.config().episode_length;
          }
        }
        at.step = steps;
        at.last = done || bad != nullptr;
        notify([&](TrainerObserver& o) { o.on_eval_step(info(), at); });
      }
      if (bad != nullptr) {
        drop_episode(bad, state_.step, false, nullptr);
        continue;
      }
      state_.dropped_in_a_row = 0;
      returns.push_back(total);
      if (ranks > 1) {
        shared[2 * static_cast<std::size_t>(e)] = total;
        shared[2 * static_cast<std::size_t>(e) + 1] = 1.0;
      }
    }
    if (ranks > 1) {
      comm().allreduce_sum(std::span<double>(shared));
      returns.clear();
      for (std::size_t e = 0; e < shared.size(); e += 2) {
        if (shared[e + 1] != 0.0) returns.push_back(shared[e]);
      }
    }
    return summarize(returns);
  }

 private:
  // The file of `checkpoint` or of its previous one whose step is the newest that every
  // rank has; the ranks exchange their two steps (-1 for a missing previous file).
  std::filesystem::path agreed_checkpoint(const std::filesystem::path& checkpoint) {
    const std::filesystem::path previous = previous_checkpoint_path(checkpoint);
    const int ranks = comm().size();
    std::vector<double> steps(2 * static_cast<std::size_t>(ranks), 0.0);
    const auto mine = 2 * static_cast<std::size_t>(comm().rank());
    steps[mine] = static_cast<double>(read_run_state(io::CheckpointReader(checkpoint)).step);
    steps[mine + 1] = -1.0;
    if (std::filesystem::exists(previous)) {
      try {
        steps[mine + 1] = static_cast<double>(read_run_state(io::CheckpointReader(previous)).step);
      } catch (const CheckpointError&) {
        // an unreadable previous file is no candidate; the current one may still be agreed on
      }
    }
    comm().allreduce_sum(std::span<double>(steps));
    const auto every_rank_has = [&](double step) {
      for (std::size_t r = 0; r < steps.size(); r += 2) {
        if (steps[r] != step && steps[r + 1] != step) return false;
      }
      return true;
    };
    double agreed = -1.0;
    for (const double step : steps) {
      if (step > agreed && every_rank_has(step)) agreed = step;
    }
    if (agreed < 0.0) {
      throw CheckpointError(checkpoint.string() + ": the ranks' checkpoints (and the ones kept before them) are of "
                            "different steps (this one: " + std::to_string(static_cast<long>(steps[mine])) +
                            "); they are not of one run");
    }
    return steps[mine] == agreed ? checkpoint : previous;
  }

  using Clock = std::chrono::steady_clock;

  // Whether the run stops at this episode end (stop_at reached, a stop requested, or an
  // observer asks). Across processes the ranks agree: one rank's request stops all.
  bool stopping() {
    bool stop = (config_.stop_at >= 0 && state_.step >= config_.stop_at) ||
                (config_.stop_requested != nullptr && config_.stop_requested->load());
    const RunInfo now = info();
    for (TrainerObserver* o : observers_) stop = o->should_stop(now) || stop;
    if (comm().size() > 1) {
      double any = stop ? 1.0 : 0.0;
      comm().allreduce_sum(std::span<double>(&any, 1));
      stop = any > 0.0;
    }
    return stop;
  }

  Communicator& comm() const noexcept { return agent_.learner().communicator(); }

  // What every report carries.
  RunInfo info() const {
    return {.state = state_,
            .config = config_,
            .wall_seconds = std::chrono::duration<double>(Clock::now() - start_).count(),
            .start_step = start_step_,
            .skipped_updates = agent_.skipped_updates(),
            .restored_weights = agent_.restored_weights(),
            .value_scale = agent_.learner().scale().value()};
  }

  // Calls `f` on metrics.csv, the progress line and the added observers, in that order.
  template <typename F>
  void notify(F&& f) {
    if (metrics_.is_open()) f(static_cast<TrainerObserver&>(metrics_));
    if (progress_) f(static_cast<TrainerObserver&>(*progress_));
    for (TrainerObserver* o : observers_) f(*o);
  }

  static EvalResult summarize(const std::vector<double>& r) {
    EvalResult out;
    out.episodes = static_cast<int>(r.size());
    if (r.empty()) return out;
    for (double x : r) out.mean += x;
    out.mean /= static_cast<double>(r.size());
    for (double x : r) out.std += (x - out.mean) * (x - out.mean);
    out.std = std::sqrt(out.std / static_cast<double>(r.size()));
    return out;
  }

  // What is not finite in a step's result ("observation", "reward"), or nullptr. The
  // reward is checked as the float the buffer stores.
  template <typename Result>
  static const char* non_finite(const Result& res) {
    if (!res.observation.allFinite()) return "observation";
    if (!std::isfinite(static_cast<float>(res.reward))) return "reward";
    return nullptr;
  }

  // The agent's decision, or nullptr when it has no finite action for a finite
  // observation (even after restoring its last good weights).
  const typename AgentType::Decision* decide(const typename AgentType::Obs& obs, const ActOptions& options) {
    try {
      return &agent_.act(obs, options);
    } catch (const NumericError&) {
      return nullptr;
    }
  }

  // Counts an episode dropped for a non-finite `what` at `step` (training episodes,
  // with their `stats`, are reported to the observers); too many in a row stop the run.
  void drop_episode(const char* what, long step, bool training, const EpisodeStats* stats) {
    if (training && comm().size() > 1) {
      throw NumericError("Trainer: the environment returned a non-finite " + std::string(what) + " at step " +
                         std::to_string(step) + "; training across processes cannot drop an episode (the ranks update in lockstep)");
    }
    ++state_.dropped_episodes;
    ++state_.dropped_in_a_row;
    if (training) {
      ++state_.episode;
      agent_.check_weights();
      const EpisodeReport report{.episode_return = 0, .dropped = what, .stats = *stats};
      notify([&](TrainerObserver& o) { o.on_episode_end(info(), report); });
    }
    if (state_.dropped_in_a_row >= config_.max_dropped_in_a_row) {
      throw NumericError("Trainer: the environment returned a non-finite " + std::string(what) + " at step " +
                         std::to_string(step) + (training ? " (training), " : " (evaluation), ") + std::to_string(state_.dropped_in_a_row) +
                         " episodes in a row; " + std::to_string(state_.dropped_episodes) + " dropped in all");
    }
  }

  void run_episode(long seed_steps) {
    EpisodeStats stats;
    auto obs = env_.reset(config_.env_seed + static_cast<std::uint64_t>(state_.episode));
    if (!obs.allFinite()) return drop_episode("observation (at reset)", state_.step, true, &stats);
    episode_.begin(obs);
    double total = 0;
    bool first = true;
    // The episode length is the time limit: an environment that never ends an episode
    // cannot hang training.
    for (long steps = 1;; ++steps) {
      const bool random = state_.step <= seed_steps;
      const auto t0 = Clock::now();
      const auto* d = decide(obs, {.policy = random ? ActingPolicy::random : ActingPolicy::planner, .first_step = first});
      if (d == nullptr) return drop_episode("action (for a finite observation)", state_.step, true, &stats);
      if (!random) {
        stats.plan_seconds += std::chrono::duration<double>(Clock::now() - t0).count();
        ++stats.plans;
      }
      const auto res = env_.step(d->action);
      if (res.terminated && !agent_.config().model.episodic) {
        throw ConfigError("Trainer: the environment ended an episode in a terminal state at step " +
                          std::to_string(state_.step) +
                          ", but the model is not episodic: set ModelConfig::episodic (bmpc-train --episodic) so "
                          "that the value does not bootstrap through terminations");
      }
      // A non-finite result is not stored; the step and its update still count.
      const char* bad = non_finite(res);
      if (bad == nullptr) {
        if (agent_.stores_plans()) {
          episode_.append(res.observation, d->action, static_cast<float>(res.reward), d->mean, d->std, d->value,
                          res.terminated);
        } else {  // no policy imitates: nothing of the plan is stored (docs/recipes.md §3.8)
          episode_.append(res.observation, d->action, static_cast<float>(res.reward), missing_, missing_,
                          std::numeric_limits<float>::quiet_NaN(), res.terminated);
        }
      }
      if (state_.step == seed_steps) {
        if (agent_.buffer().num_episodes() == 0) {
          throw Error("Trainer: the seed phase (" + std::to_string(seed_steps) +
                      " steps) ended before the first episode finished; raise seed_steps");
        }
        for (long i = 0; i < seed_steps; ++i) update(UpdatePhase::pretraining, stats);
      } else if (state_.step > seed_steps) {
        update(UpdatePhase::training, stats);
      }
      ++state_.step;
      if (bad != nullptr) return drop_episode(bad, state_.step - 1, true, &stats);
      total += res.reward;
      obs = res.observation;
      first = false;
      notify([&](TrainerObserver& o) { o.on_step(info()); });
      if (res.terminated || res.truncated || steps >= agent_.config().episode_length) {
        // Ranks update in lockstep, one update per step: their episodes must be equally long.
        if (comm().size() > 1 && steps != agent_.config().episode_length) {
          throw Error("Trainer: an episode ended after " + std::to_string(steps) + " of " +
                      std::to_string(agent_.config().episode_length) +
                      " steps; training across processes needs episodes that last episode_length steps");
        }
        break;
      }
    }
    agent_.add_episode(episode_);
    state_.dropped_in_a_row = 0;
    ++state_.episode;
    train_returns_.push_back(total);
    const EpisodeReport report{.episode_return = total, .dropped = nullptr, .stats = stats};
    notify([&](TrainerObserver& o) { o.on_episode_end(info(), report); });
  }

  void update(UpdatePhase phase, EpisodeStats& stats) {
    const UpdateInfo<float> result = agent_.update(phase);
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
  Episode<D.obs, D.action> episode_;
  const ActionVector<D.action> missing_ = ActionVector<D.action>::Constant(std::numeric_limits<float>::quiet_NaN());
  std::vector<double> train_returns_;
  EvalResult last_mpc_eval_, last_policy_eval_;
  MetricsCsv metrics_;
  std::optional<ProgressLine> progress_;
  std::vector<TrainerObserver*> observers_;
  Clock::time_point start_ = Clock::now();
  std::int64_t start_step_ = 0;
  long last_checkpoint_ = 0;
};

}  // namespace bmpc
