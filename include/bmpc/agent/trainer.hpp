#pragma once
/// \file
/// \brief The online training loop (docs/algorithm.md §6), generic over the environment:
/// seed phase, pretraining, one update per step, the episode length as a time limit,
/// periodic evaluation of the MPC and the network policy, metrics in CSV, a progress
/// line, checkpoints (with an exported policy beside each) and resume.

#include <charconv>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <deque>
#include <filesystem>
#include <fstream>
#include <limits>
#include <string_view>
#include <string>
#include <utility>
#include <vector>

#include "bmpc/agent/agent.hpp"
#include "bmpc/agent/checkpoint.hpp"
#include "bmpc/agent/trainer_config.hpp"
#include "bmpc/deploy/model_file.hpp"
#include "bmpc/env/environment.hpp"
#include "bmpc/error.hpp"
#include "bmpc/io/checkpoint.hpp"
#include "bmpc/io/config_text.hpp"
#include "bmpc/io/file.hpp"
#include "bmpc/io/state.hpp"

namespace bmpc {

/// Where a training run stands (kept in checkpoints so that a run can resume).
struct RunState {
  std::int64_t step = 0;              ///< environment steps done
  std::int64_t episode = 0;           ///< training episodes done
  std::int64_t evaluations = 0;       ///< evaluations done
  std::int64_t next_eval = 0;         ///< step of the next evaluation
  std::int64_t dropped_episodes = 0;  ///< episodes dropped for a non-finite observation or reward
  std::int64_t dropped_in_a_row = 0;  ///< of those, the latest ones in a row

  /// The trainer's state entries (docs/design.md, "State").
  template <typename V>
  void visit_state(V&& v) {
    visit_state_of(*this, v);
  }
  /// The trainer's state entries, read only.
  template <typename V>
  void visit_state(V&& v) const {
    visit_state_of(*this, v);
  }

 private:
  template <typename Self, typename V>
  static void visit_state_of(Self& s, V& v) {
    v.tensor("trainer.step", state::one(s.step), Check::count, Kind::bookkeeping);
    v.tensor("trainer.episode", state::one(s.episode), Check::count, Kind::bookkeeping);
    v.tensor("trainer.evaluations", state::one(s.evaluations), Check::count, Kind::bookkeeping);
    v.tensor("trainer.next_eval", state::one(s.next_eval), Check::count, Kind::bookkeeping);
    v.tensor("trainer.dropped_episodes", state::one(s.dropped_episodes), Check::count, Kind::bookkeeping);
    v.tensor("trainer.dropped_in_a_row", state::one(s.dropped_in_a_row), Check::count, Kind::bookkeeping);
  }
};

/// The columns of metrics.csv (docs/configuration.md describes each).
inline constexpr const char* metrics_header =
    "kind,step,episode,return,eval_mpc_mean,eval_mpc_std,eval_policy_mean,eval_policy_std,"
    "consistency_loss,reward_loss,value_loss,model_loss,model_grad_norm,policy_loss,policy_grad_norm,"
    "kl_scale,policy_std,kl,skipped_updates,dropped_episodes,restored_weights,plan_ms,steps_per_s,wall_s";

/// \brief The part of a metrics.csv text that a run resumed at `at` keeps: the header
/// and the rows written before its checkpoint. The checkpoint follows the `train` (or
/// `dropped`) row of its last episode, so those rows are kept up to `at.episode`; an
/// `eval` row of the checkpoint's step came before it only when it moved `next_eval`
/// past the step (the final evaluation). A last line without its newline (an
/// interrupted write) is dropped. Returns "" for a text without a complete header line;
/// throws Error naming `source` for other columns or a malformed row.
inline std::string metrics_rows_up_to(std::string_view text, const RunState& at, const std::string& source) {
  const std::size_t header_end = text.find('\n');
  if (header_end == std::string_view::npos) return {};
  if (text.substr(0, header_end) != metrics_header) {
    throw Error(source + ": its columns are not this version's; move it away to resume into this folder");
  }
  std::size_t keep = header_end + 1;
  long line = 1;
  for (std::size_t begin = keep; begin < text.size();) {
    const std::size_t end = text.find('\n', begin);
    if (end == std::string_view::npos) break;  // interrupted write
    ++line;
    // kind, step, episode: the first three fields.
    std::string_view row = text.substr(begin, end - begin);
    std::string_view field[3];
    for (auto& f : field) {
      const std::size_t comma = row.find(',');
      f = row.substr(0, comma);
      row = comma == std::string_view::npos ? std::string_view() : row.substr(comma + 1);
    }
    auto number = [](std::string_view digits) {
      std::int64_t v = -1;
      const auto [ptr, ec] = std::from_chars(digits.data(), digits.data() + digits.size(), v);
      return ec == std::errc() && ptr == digits.data() + digits.size() && !digits.empty() ? v : -1;
    };
    const std::int64_t step = number(field[1]), episode = number(field[2]);
    if (step < 0 || episode < 0) throw Error(source + ": line " + std::to_string(line) + " is not a metrics row");
    const bool eval = field[0] == "eval";
    if (eval ? (step < at.step || (step == at.step && at.next_eval > at.step)) : episode <= at.episode) {
      // Rows are in step order: the first one past the checkpoint ends what is kept.
      keep = end + 1;
      begin = end + 1;
    } else {
      break;
    }
  }
  return std::string(text.substr(0, keep));
}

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

/// Mean and standard deviation of evaluation returns.
struct EvalResult {
  double mean = 0;   ///< mean return
  double std = 0;    ///< population standard deviation of the returns
  int episodes = 0;  ///< episodes evaluated (0: no evaluation yet)
};

/// \brief Steps per second over the recent past (about the last `window` seconds): the
/// progress line's rate and ETA, so that a fast random seed phase or a long pretraining
/// does not skew them for the rest of the run.
class RecentRate {
 public:
  /// A rate over about the last `window_seconds`.
  explicit RecentRate(double window_seconds = 60.0) : window_(window_seconds) {}

  /// Records that the run reached `step` at `seconds` (non-decreasing).
  void add(double seconds, long step) {
    latest_ = {seconds, step};
    if (samples_.empty() || seconds - samples_.back().first >= 1.0) samples_.emplace_back(seconds, step);
    // Keep the newest sample at least `window` old as the start.
    while (samples_.size() > 1 && samples_[1].first <= seconds - window_) samples_.pop_front();
  }
  /// Steps per second between the window's start and the latest step; 0 before time passes.
  double rate() const {
    if (samples_.empty()) return 0.0;
    const double dt = latest_.first - samples_.front().first;
    return dt > 0 ? static_cast<double>(latest_.second - samples_.front().second) / dt : 0.0;
  }

 private:
  double window_;
  std::deque<std::pair<double, long>> samples_;  // about one a second
  std::pair<double, long> latest_{0.0, 0};
};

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

  /// Continues from a checkpoint written by an earlier run: the agent's sections and
  /// this trainer's position are validated first, then applied (a file that fails
  /// validation changes nothing and throws CheckpointError).
  void resume(const std::filesystem::path& checkpoint) {
    state_ = load_training_checkpoint(agent_, checkpoint);
    last_checkpoint_ = state_.step;
  }

  /// Writes the checkpoint (the agent's sections, this trainer's settings and position)
  /// and, with export_policy, the exported model; both atomically and durably.
  void save() {
    if (!agent_.weights_finite()) {
      throw NumericError("Trainer: the weights are not finite; " + checkpoint_path().string() + " is left as it was");
    }
    make_output_dir();
    save_training_checkpoint(agent_, config_, state_, checkpoint_path());
    if (config_.export_policy) export_policy(agent_.model(), agent_.config(), policy_path());
    last_checkpoint_ = state_.step;
  }

  /// Runs until total_steps (or stop_at, or a stop request), whole episodes at a time. A run resumed from
  /// its final checkpoint has nothing left to do.
  void run() {
    if (state_.step >= config_.total_steps) return;
    open_metrics();
    start_ = Clock::now();
    start_step_ = state_.step;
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
    print_progress(true);
    if (config_.progress != nullptr && config_.progress_is_terminal) std::fputc('\n', config_.progress);
  }

  /// Mean return of eval_episodes evaluation episodes (no exploration, not stored).
  /// Episodes with a non-finite observation or reward are dropped (counted) and not
  /// averaged.
  EvalResult evaluate(ActingPolicy policy) {
    std::vector<double> returns;
    for (int e = 0; e < config_.eval_episodes; ++e) {
      const std::uint64_t seed = 1'000'000'007ull + static_cast<std::uint64_t>(state_.evaluations) * 1000 + e;
      auto obs = eval_env_.reset(seed);
      const char* bad = obs.allFinite() ? nullptr : "observation (at reset)";
      double total = 0;
      long steps = 0;
      for (bool first = true; bad == nullptr; first = false) {
        const auto* d = decide(obs, {.policy = policy, .first_step = first, .noise = Noise::none});
        if (d == nullptr) {
          bad = "action (for a finite observation)";
          break;
        }
        const auto res = eval_env_.step(d->action);
        if ((bad = non_finite(res)) != nullptr) break;
        total += res.reward;
        obs = res.observation;
        if (res.terminated || res.truncated || ++steps >= agent_.config().episode_length) break;
      }
      if (bad != nullptr) {
        drop_episode(bad, state_.step, false);
        continue;
      }
      state_.dropped_in_a_row = 0;
      returns.push_back(total);
    }
    return summarize(returns);
  }

 private:
  using Clock = std::chrono::steady_clock;

  struct EpisodeStats {
    double consistency = 0, reward = 0, value = 0, model = 0, model_norm = 0, policy = 0, policy_norm = 0,
           policy_std = 0, kl = 0, plan_seconds = 0;
    long updates = 0, policy_updates = 0, plans = 0;
  };

  // Whether the run stops at this episode end (stop_at reached or a stop requested).
  bool stopping() const noexcept {
    return (config_.stop_at >= 0 && state_.step >= config_.stop_at) ||
           (config_.stop_requested != nullptr && config_.stop_requested->load());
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

  // Counts an episode dropped for a non-finite `what` at `step` (training episodes get a
  // `dropped` row); too many in a row stop the run.
  void drop_episode(const char* what, long step, bool training) {
    ++state_.dropped_episodes;
    ++state_.dropped_in_a_row;
    if (training) {
      ++state_.episode;
      agent_.check_weights();
      write_dropped_row();
    }
    if (state_.dropped_in_a_row >= config_.max_dropped_in_a_row) {
      throw NumericError("Trainer: the environment returned a non-finite " + std::string(what) + " at step " +
                         std::to_string(step) + (training ? " (training), " : " (evaluation), ") + std::to_string(state_.dropped_in_a_row) +
                         " episodes in a row; " + std::to_string(state_.dropped_episodes) + " dropped in all");
    }
  }

  void run_episode(long seed_steps) {
    auto obs = env_.reset(config_.env_seed + static_cast<std::uint64_t>(state_.episode));
    if (!obs.allFinite()) return drop_episode("observation (at reset)", state_.step, true);
    episode_.begin(obs);
    EpisodeStats stats;
    double total = 0;
    bool first = true;
    // The episode length is the time limit: an environment that never ends an episode
    // cannot hang training.
    for (long steps = 1;; ++steps) {
      const bool random = state_.step <= seed_steps;
      const auto t0 = Clock::now();
      const auto* d = decide(obs, {.policy = random ? ActingPolicy::random : ActingPolicy::planner, .first_step = first});
      if (d == nullptr) return drop_episode("action (for a finite observation)", state_.step, true);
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
        for (long i = 0; i < seed_steps; ++i) accumulate(stats, agent_.update(UpdatePhase::pretraining));
      } else if (state_.step > seed_steps) {
        accumulate(stats, agent_.update(UpdatePhase::training));
      }
      ++state_.step;
      if (bad != nullptr) return drop_episode(bad, state_.step - 1, true);
      total += res.reward;
      obs = res.observation;
      first = false;
      print_progress(false);
      if (res.terminated || res.truncated || steps >= agent_.config().episode_length) break;
    }
    agent_.add_episode(episode_);
    state_.dropped_in_a_row = 0;
    ++state_.episode;
    train_returns_.push_back(total);
    write_train_row(total, stats);
  }

  static void accumulate(EpisodeStats& s, const UpdateInfo<float>& info) {
    if (info.skipped) return;
    ++s.updates;
    s.consistency += info.model.consistency;
    s.reward += info.model.reward;
    s.value += info.model.value;
    s.model += info.model.total;
    s.model_norm += info.model_grad_norm;
    if (info.policy_updated) {
      ++s.policy_updates;
      s.policy += info.policy_loss;
      s.policy_norm += info.policy_grad_norm;
      s.policy_std += info.policy_std;
      s.kl += info.kl;
    }
  }

  void evaluate_all() {
    if (config_.eval_episodes > 0) {
      last_mpc_eval_ = evaluate(ActingPolicy::planner);
      if (config_.eval_network_policy) last_policy_eval_ = evaluate(ActingPolicy::network);
      have_eval_ = true;
      write_eval_row();
    }
    ++state_.evaluations;
    state_.next_eval = (state_.step / config_.eval_every + 1) * config_.eval_every;
  }

  void make_output_dir() const {
    std::error_code ec;
    std::filesystem::create_directories(config_.output_dir, ec);
    if (ec) throw Error("Trainer: cannot create the output folder " + config_.output_dir.string() + ": " + ec.message());
  }

  // ---- metrics and progress

  void open_metrics() {
    if (config_.output_dir.empty() || metrics_.is_open()) return;
    make_output_dir();
    io::write_file_atomically(config_path(), "Trainer", config_text());
    const auto path = metrics_path();
    // A new run starts the file; a resumed one (even at step 0, stopped after its first
    // evaluation) keeps what its checkpoint has seen.
    bool fresh = (state_.step == 0 && state_.evaluations == 0) || !std::filesystem::exists(path);
    if (!fresh) {
      // Resuming: drop the rows written after the checkpoint (they are run again), in a
      // copy renamed over the file, so that an interruption here loses nothing.
      const auto bytes = io::read_file(path);
      if (!bytes) throw Error("Trainer: cannot read " + path.string());
      const std::string_view text(bytes->data(), bytes->size());
      const std::string kept = metrics_rows_up_to(text, state_, path.string());
      fresh = kept.empty();
      if (!fresh && kept.size() != text.size()) {
        io::write_file_atomically(path, "Trainer", kept);
      }
    }
    metrics_.open(path, fresh ? std::ios::trunc : std::ios::app);
    if (!metrics_) throw Error("Trainer: cannot write " + path.string());
    if (fresh) metrics_ << metrics_header << '\n';
    flush_metrics();
  }

  void flush_metrics() {
    metrics_.flush();
    if (!metrics_) throw Error("Trainer: writing " + metrics_path().string() + " failed (disk full?)");
  }

  // "skipped,dropped,restored,plan_ms,steps_per_s,wall_s" (plan_ms empty when `plan_ms` is).
  std::string counters_and_timing(const std::string& plan_ms) const {
    std::string out = std::to_string(agent_.skipped_updates()) + ',' + std::to_string(state_.dropped_episodes) + ',' +
                      std::to_string(agent_.restored_weights()) + ',';
    if (config_.timing_columns) out += plan_ms + ',' + number(rate()) + ',' + number(wall());
    else out += ",,";
    return out;
  }

  // A metrics value: the shortest text that reads back to the same number (3e-07, not
  // 0.000000), in the value's own precision.
  template <typename T>
  static std::string number(T v) {
    return io::shortest_number(v);
  }

  void write_dropped_row() {
    if (!metrics_.is_open()) return;
    metrics_ << "dropped," << state_.step << ',' << state_.episode << ",,,,,,,,,,,,,"
             << number(agent_.learner().scale().value()) << ",,," << counters_and_timing("") << '\n';
    flush_metrics();
  }

  double wall() const { return std::chrono::duration<double>(Clock::now() - start_).count(); }
  double rate() const {
    const double w = wall();
    return w > 0 ? static_cast<double>(state_.step - start_step_) / w : 0.0;
  }

  void write_train_row(double total, const EpisodeStats& s) {
    if (!metrics_.is_open()) return;
    auto avg = [](double v, long n) { return n > 0 ? number(v / static_cast<double>(n)) : std::string(); };
    metrics_ << "train," << state_.step << ',' << state_.episode << ',' << number(total) << ",,,,,"
             << avg(s.consistency, s.updates) << ',' << avg(s.reward, s.updates) << ','
             << avg(s.value, s.updates) << ',' << avg(s.model, s.updates) << ','
             << avg(s.model_norm, s.updates) << ',' << avg(s.policy, s.policy_updates) << ','
             << avg(s.policy_norm, s.policy_updates) << ',' << number(agent_.learner().scale().value()) << ','
             << avg(s.policy_std, s.policy_updates) << ',' << avg(s.kl, s.policy_updates) << ','
             << counters_and_timing(avg(1000.0 * s.plan_seconds, s.plans)) << '\n';
    flush_metrics();
  }

  void write_eval_row() {
    if (!metrics_.is_open()) return;
    // An evaluation whose episodes were all dropped has no mean: empty fields.
    auto mean_std = [this](const EvalResult& r) {
      if (r.episodes == 0) return std::string(",");
      return number(r.mean) + ',' + number(r.std);
    };
    metrics_ << "eval," << state_.step << ',' << state_.episode << ",," << mean_std(last_mpc_eval_) << ',';
    if (config_.eval_network_policy) metrics_ << mean_std(last_policy_eval_);
    else metrics_ << ',';
    metrics_ << ",,,,,,,," << number(agent_.learner().scale().value()) << ",,," << counters_and_timing("") << '\n';
    flush_metrics();
  }

  static std::string duration(double seconds) {
    if (!std::isfinite(seconds) || seconds < 0) return "?";
    const long s = static_cast<long>(seconds);
    char buf[32];
    if (s >= 3600) std::snprintf(buf, sizeof(buf), "%ldh%02ldm", s / 3600, (s % 3600) / 60);
    else std::snprintf(buf, sizeof(buf), "%ldm%02lds", s / 60, s % 60);
    return buf;
  }

  void print_progress(bool force) {
    if (config_.progress == nullptr) return;
    const double now = wall();
    const double interval = config_.progress_is_terminal ? 0.5 : config_.progress_interval;
    recent_.add(now, static_cast<long>(state_.step));
    if (!force && now - last_print_ < interval) return;
    last_print_ = now;
    // The recent rate; in the seed phase (random actions, fast) the ETA is unknown.
    const double r = recent_.rate();
    const bool seeding = state_.step <= agent_.config().seed_steps;
    const double eta = r > 0 && !seeding ? static_cast<double>(config_.total_steps - state_.step) / r : -1.0;
    char line[256];
    int n = std::snprintf(line, sizeof(line), "step %ld/%ld (%.1f%%) | %.1f steps/s | ETA %s | episode %ld",
                          static_cast<long>(state_.step), config_.total_steps,
                          100.0 * static_cast<double>(state_.step) / static_cast<double>(config_.total_steps), r,
                          duration(eta).c_str(), static_cast<long>(state_.episode));
    if (!train_returns_.empty() && n > 0 && n < static_cast<int>(sizeof(line))) {
      n += std::snprintf(line + n, sizeof(line) - static_cast<std::size_t>(n), " | train return %.1f",
                         train_returns_.back());
    }
    if (have_eval_ && n > 0 && n < static_cast<int>(sizeof(line))) {
      n += std::snprintf(line + n, sizeof(line) - static_cast<std::size_t>(n), " | eval mpc %.1f policy %.1f",
                         last_mpc_eval_.mean, last_policy_eval_.mean);
    }
    if (config_.progress_is_terminal) {
      std::fprintf(config_.progress, "\r%-120s", line);
    } else {
      std::fprintf(config_.progress, "%s\n", line);
    }
    std::fflush(config_.progress);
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
  bool have_eval_ = false;
  std::ofstream metrics_;
  Clock::time_point start_;
  long start_step_ = 0;
  long last_checkpoint_ = 0;
  double last_print_ = -1e9;
  RecentRate recent_;
};

}  // namespace bmpc
