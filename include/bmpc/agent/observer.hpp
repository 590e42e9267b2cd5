#pragma once
/// \file
/// \brief What the training loop reports as it runs (docs/configuration.md,
/// "Observers"): the run's position, the summary of an episode and of an evaluation, and
/// the observer interface through which the progress line, metrics.csv, video recording,
/// a stop flag and an application's own logging or early stopping see them.

#include <atomic>
#include <cmath>
#include <cstdint>
#include <filesystem>
#include <optional>
#include <span>

#include "bmpc/agent/config.hpp"
#include "bmpc/agent/trainer_config.hpp"
#include "bmpc/core/state_entry.hpp"
#include "bmpc/model/training_batch.hpp"

namespace bmpc {

/// Where a training run stands (kept in checkpoints so that a run can resume).
struct RunState {
  std::int64_t step = 0;              ///< environment steps done
  std::int64_t episode = 0;           ///< training episodes done
  std::int64_t evaluations = 0;       ///< evaluations done
  std::int64_t next_eval = 0;         ///< step of the next evaluation
  std::int64_t dropped_episodes = 0;  ///< episodes dropped for a non-finite observation or reward
  std::int64_t dropped_in_a_row = 0;  ///< of those, the latest ones in a row
  std::int64_t metrics_bytes = 0;     ///< size of metrics.csv when the checkpoint was written
  std::int64_t ranks = 1;             ///< processes training together (docs/distributed.md)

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
    v.tensor("trainer.metrics_bytes", state::one(s.metrics_bytes), Check::count, Kind::bookkeeping);
    v.tensor("trainer.ranks", state::one(s.ranks), Check::count, Kind::bookkeeping);
  }
};

/// Mean and standard deviation of evaluation returns (for a summary with the sample
/// standard deviation and a confidence interval, see bmpc::summarize).
struct EvalResult {
  double mean = 0;   ///< mean return
  double std = 0;    ///< population standard deviation of the returns
  int episodes = 0;  ///< episodes evaluated (0: no evaluation yet)

  /// The mean and population standard deviation of `returns` (all 0 when empty).
  static EvalResult of(std::span<const double> returns) {
    EvalResult out;
    out.episodes = static_cast<int>(returns.size());
    if (returns.empty()) return out;
    for (double x : returns) out.mean += x;
    out.mean /= static_cast<double>(returns.size());
    for (double x : returns) out.std += (x - out.mean) * (x - out.mean);
    out.std = std::sqrt(out.std / static_cast<double>(returns.size()));
    return out;
  }
};

/// Where the learner of an online run stands (Trainer::run_online), as its report says.
struct OnlineProgress {
  long updates = 0;         ///< updates run, pretraining included
  long owed_updates = 0;    ///< due and not yet run: the learner is behind by these
  long missed_updates = 0;  ///< forgiven beyond OnlineConfig::max_update_debt
  long dropped = 0;         ///< records the full queue refused
};

/// What every report carries: the run's position and the agent's counters.
struct RunInfo {
  const RunState& state;         ///< after the event
  const TrainerConfig& config;   ///< the run's settings
  double wall_seconds = 0;       ///< since this process started the run
  std::int64_t start_step = 0;   ///< the step this process started the run at
  long seed_steps = 0;           ///< the agent's seed phase (random actions) in steps
  long skipped_updates = 0;      ///< updates skipped for a non-finite loss or gradient
  long restored_weights = 0;     ///< times the last good weights were restored
  float value_scale = 1;         ///< the policy loss's running scale
  std::optional<OnlineProgress> online{};  ///< the learner's progress, in an online run

  /// Steps per second since this process started the run (0 before time passes).
  double steps_per_second() const noexcept {
    return wall_seconds > 0 ? static_cast<double>(state.step - start_step) / wall_seconds : 0.0;
  }
};

/// The sums of one training episode's updates and plans (averages: sum / count).
struct EpisodeStats {
  double consistency = 0;   ///< consistency losses
  double reward = 0;        ///< reward losses
  double value = 0;         ///< value losses
  double model = 0;         ///< weighted model losses
  double model_norm = 0;    ///< model gradient norms before clipping
  double policy = 0;        ///< policy losses
  double policy_norm = 0;   ///< policy gradient norms before clipping
  double policy_std = 0;    ///< mean policy standard deviations
  double kl = 0;            ///< KL terms
  double plan_seconds = 0;  ///< wall time of the acting plans
  long updates = 0;         ///< updates that were not skipped
  long policy_updates = 0;  ///< of those, with a policy step
  long plans = 0;           ///< acting plans

  /// Adds one update's losses (a skipped update adds nothing).
  void add(const UpdateInfo<float>& info) {
    if (info.skipped) return;
    ++updates;
    consistency += info.model.consistency;
    reward += info.model.reward;
    value += info.model.value;
    model += info.model.total;
    model_norm += info.model_grad_norm;
    if (info.policy_updated) {
      ++policy_updates;
      policy += info.policy_loss;
      policy_norm += info.policy_grad_norm;
      policy_std += info.policy_std;
      kl += info.kl;
    }
  }
};

/// A training episode that ended (stored in the buffer) or was dropped.
struct EpisodeReport {
  double episode_return = 0;      ///< sum of its rewards (0 when dropped)
  const char* dropped = nullptr;  ///< what was not finite ("observation", …), or nullptr
  const EpisodeStats& stats;      ///< its updates and plans
};

/// One moment of an evaluation episode: right after the reset (step 0) and after every
/// step, with the environment in that state (a video recorder renders it then).
struct EvalStep {
  ActingPolicy policy;  ///< planner or network
  int episode = 0;      ///< index within this evaluation
  long step = 0;        ///< steps taken in the episode
  bool last = false;    ///< the episode ends here (done, dropped or at its length)
};

/// An evaluation that finished.
struct EvalReport {
  const EvalResult& mpc;      ///< the planner's returns
  const EvalResult* network;  ///< the network policy's, or nullptr when not evaluated
};

/// \brief Receives the training loop's reports; every method's default does nothing.
/// Add one with Trainer::add_observer. Calls come from the thread that runs the
/// trainer, in the loop's order; an exception thrown here ends the run (after the last
/// checkpoint, which stays as it was).
class TrainerObserver {
 public:
  virtual ~TrainerObserver() = default;
  /// run() starts (fresh or resumed).
  virtual void on_run_begin(const RunInfo&) {}
  /// After every training environment step (and its update, if any).
  virtual void on_step(const RunInfo&) {}
  /// After every update, pretraining ones included.
  virtual void on_update(const RunInfo&, const UpdateInfo<float>&) {}
  /// A training episode ended or was dropped.
  virtual void on_episode_end(const RunInfo&, const EpisodeReport&) {}
  /// An evaluation episode is at `step` (see EvalStep).
  virtual void on_eval_step(const RunInfo&, const EvalStep&) {}
  /// An evaluation of both policies finished.
  virtual void on_evaluation(const RunInfo&, const EvalReport&) {}
  /// A checkpoint was written to `path`.
  virtual void on_checkpoint(const RunInfo&, const std::filesystem::path& /*path*/) {}
  /// run() returns normally.
  virtual void on_run_end(const RunInfo&) {}
  /// Polled at every episode end: true stops the run there, with a checkpoint (as
  /// TrainerConfig::stop_at does), e.g. for early stopping. In an online run
  /// (Trainer::run_online) it is also polled after every step, before on_step: true
  /// makes that step the episode's last, as a robot stops.
  virtual bool should_stop(const RunInfo&) { return false; }
};

/// \brief Stops the run at the first episode end after `flag` reads true (online: at the
/// step in progress), with a checkpoint. Setting an std::atomic<bool> is async-signal-safe, so a SIGINT or
/// SIGTERM handler can end a run this way without losing its progress.
class StopFlag : public TrainerObserver {
 public:
  /// Polls `flag` (not owned; it must outlive the run).
  explicit StopFlag(const std::atomic<bool>& flag) noexcept : flag_(flag) {}
  bool should_stop(const RunInfo&) override { return flag_.load(); }

 private:
  const std::atomic<bool>& flag_;
};

}  // namespace bmpc
