#pragma once
/// \file
/// \brief The progress line: step, recent rate, ETA, the latest training return and
/// evaluation, and in an online run the learner's rate and how far it is behind, printed
/// as a TrainerObserver.

#include <cmath>
#include <cstdio>
#include <deque>
#include <string>
#include <utility>

#include "bmpc/agent/observer.hpp"

namespace bmpc {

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

/// \brief Prints the progress line to a FILE: rewritten in place (carriage return) on a
/// terminal every half second, otherwise a line every `interval` seconds, and once more
/// when the run ends. In an online run it adds the learner's recent updates per second
/// and the updates it owes (it is behind by these), missed and the records dropped.
class ProgressLine : public TrainerObserver {
 public:
  /// Prints to `out` (not owned, e.g. stdout); `terminal`: rewrite one line (e.g.
  /// `isatty(fileno(stdout))`); otherwise a line every `interval` seconds.
  explicit ProgressLine(std::FILE* out, bool terminal = false, double interval = 10.0)
      : out_(out), terminal_(terminal), interval_(terminal ? 0.5 : interval) {}

  void on_step(const RunInfo& run) override { print(run, false); }
  void on_episode_end(const RunInfo&, const EpisodeReport& e) override {
    if (e.dropped == nullptr) {
      last_return_ = e.episode_return;
      have_return_ = true;
    }
  }
  void on_evaluation(const RunInfo&, const EvalReport& e) override {
    if (e.mpc.episodes == 0 && (e.network == nullptr || e.network->episodes == 0)) return;
    eval_mpc_ = e.mpc.mean;
    eval_policy_ = e.network != nullptr ? e.network->mean : 0.0;
    have_eval_ = true;
  }
  void on_run_end(const RunInfo& run) override {
    print(run, true);
    if (terminal_) std::fputc('\n', out_);
    std::fflush(out_);
  }

 private:
  static std::string duration(double seconds) {
    if (!std::isfinite(seconds) || seconds < 0) return "?";
    const long s = static_cast<long>(seconds);
    char buf[32];
    if (s >= 3600) std::snprintf(buf, sizeof(buf), "%ldh%02ldm", s / 3600, (s % 3600) / 60);
    else std::snprintf(buf, sizeof(buf), "%ldm%02lds", s / 60, s % 60);
    return buf;
  }

  void print(const RunInfo& run, bool force) {
    const double now = run.wall_seconds;
    const long step = static_cast<long>(run.state.step);
    recent_.add(now, step);
    if (run.online) recent_updates_.add(now, run.online->updates);
    if (!force && now - last_print_ < interval_) return;
    last_print_ = now;
    // The recent rate; in the seed phase (random actions, fast) the ETA is unknown.
    const double r = recent_.rate();
    const long total = run.config.total_steps;
    const double eta = r > 0 && step > run.seed_steps ? static_cast<double>(total - step) / r : -1.0;
    char line[384];
    int n = std::snprintf(line, sizeof(line), "step %ld/%ld (%.1f%%) | %.1f steps/s | ETA %s | episode %ld", step,
                          total, 100.0 * static_cast<double>(step) / static_cast<double>(total), r,
                          duration(eta).c_str(), static_cast<long>(run.state.episode));
    if (have_return_ && n > 0 && n < static_cast<int>(sizeof(line))) {
      n += std::snprintf(line + n, sizeof(line) - static_cast<std::size_t>(n), " | train return %.1f", last_return_);
    }
    if (have_eval_ && n > 0 && n < static_cast<int>(sizeof(line))) {
      n += std::snprintf(line + n, sizeof(line) - static_cast<std::size_t>(n), " | eval mpc %.1f policy %.1f",
                         eval_mpc_, eval_policy_);
    }
    if (run.online && n > 0 && n < static_cast<int>(sizeof(line))) {
      const OnlineProgress& o = *run.online;
      n += std::snprintf(line + n, sizeof(line) - static_cast<std::size_t>(n), " | learner %.1f updates/s, %ld owed",
                         recent_updates_.rate(), o.owed_updates);
      if (o.missed_updates > 0 && n > 0 && n < static_cast<int>(sizeof(line))) {
        n += std::snprintf(line + n, sizeof(line) - static_cast<std::size_t>(n), ", %ld missed", o.missed_updates);
      }
      if (o.dropped > 0 && n > 0 && n < static_cast<int>(sizeof(line))) {
        n += std::snprintf(line + n, sizeof(line) - static_cast<std::size_t>(n), ", %ld records dropped", o.dropped);
      }
    }
    if (terminal_) std::fprintf(out_, "\r%-120s", line);
    else std::fprintf(out_, "%s\n", line);
    std::fflush(out_);
  }

  std::FILE* out_;
  bool terminal_;
  double interval_;
  double last_print_ = -1e9;
  RecentRate recent_, recent_updates_;
  double last_return_ = 0, eval_mpc_ = 0, eval_policy_ = 0;
  bool have_return_ = false, have_eval_ = false;
};

}  // namespace bmpc
