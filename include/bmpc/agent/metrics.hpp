#pragma once
/// \file
/// \brief metrics.csv: its columns (one table, header and rows alike), the observer that
/// writes a row per training episode and evaluation, and the trimming a resumed run
/// does by the byte offset its checkpoint recorded. docs/configuration.md describes
/// each column.

#include <array>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <string>
#include <string_view>

#include "bmpc/agent/observer.hpp"
#include "bmpc/core/error.hpp"
#include "bmpc/io/config_text.hpp"
#include "bmpc/io/file.hpp"

namespace bmpc {

/// The columns of metrics.csv, in order (names in metrics_column_names).
enum class MetricsColumn : int {
  kind, step, episode, episode_return, eval_mpc_mean, eval_mpc_std, eval_policy_mean, eval_policy_std,
  consistency_loss, reward_loss, value_loss, model_loss, model_grad_norm, policy_loss, policy_grad_norm,
  kl_scale, policy_std, kl, skipped_updates, dropped_episodes, restored_weights, plan_ms, steps_per_s, wall_s,
  count
};

/// The header's names, indexed by MetricsColumn.
inline constexpr std::array<std::string_view, static_cast<int>(MetricsColumn::count)> metrics_column_names = {
    "kind", "step", "episode", "return", "eval_mpc_mean", "eval_mpc_std", "eval_policy_mean", "eval_policy_std",
    "consistency_loss", "reward_loss", "value_loss", "model_loss", "model_grad_norm", "policy_loss",
    "policy_grad_norm", "kl_scale", "policy_std", "kl", "skipped_updates", "dropped_episodes",
    "restored_weights", "plan_ms", "steps_per_s", "wall_s"};

/// metrics.csv's header line (without its newline).
inline std::string metrics_header() {
  std::string out;
  for (const auto name : metrics_column_names) (out += out.empty() ? "" : ",") += name;
  return out;
}

/// One row of metrics.csv: a field per column, empty unless set.
class MetricsRow {
 public:
  /// The field of column `c`.
  std::string& operator[](MetricsColumn c) { return fields_[static_cast<std::size_t>(c)]; }
  /// The row as a CSV line with its newline.
  std::string line() const {
    std::string out;
    for (std::size_t i = 0; i < fields_.size(); ++i) (out += i == 0 ? "" : ",") += fields_[i];
    return out + '\n';
  }

 private:
  std::array<std::string, static_cast<std::size_t>(MetricsColumn::count)> fields_;
};

/// \brief The part of a metrics.csv text a run resumed from a checkpoint keeps: its first
/// `bytes` bytes, the file as it was when the checkpoint was written. Throws Error
/// naming `source` when the text does not start with this version's header, is shorter
/// than `bytes` (not this run's file), or `bytes` does not end a line.
inline std::string_view metrics_prefix(std::string_view text, std::int64_t bytes, const std::string& source) {
  const std::string header = metrics_header() + '\n';
  if (text.substr(0, header.size()) != header) {
    throw Error(source + ": its columns are not this version's; move it away to resume into this folder");
  }
  if (bytes < static_cast<std::int64_t>(header.size()) || static_cast<std::uint64_t>(bytes) > text.size() ||
      text[static_cast<std::size_t>(bytes) - 1] != '\n') {
    throw Error(source + ": it does not match the checkpoint (" + std::to_string(text.size()) +
                " bytes, the checkpoint recorded " + std::to_string(bytes) +
                "); move it away to resume into this folder");
  }
  return text.substr(0, static_cast<std::size_t>(bytes));
}

/// \brief Writes metrics.csv: a `train` (or `dropped`) row per training episode and an
/// `eval` row per evaluation, each flushed at once. Numbers are the shortest text that
/// reads back to the same value (3e-07, not 0.000000).
class MetricsCsv : public TrainerObserver {
 public:
  /// Opens `path` for the run at `at`: a new run (step 0, no evaluation yet) or a
  /// missing file starts the file; a resumed run keeps the file's first
  /// `at.metrics_bytes` bytes (rewritten in a copy renamed over the file, so that an
  /// interruption here loses nothing) and appends. `timing`: the plan_ms, steps_per_s
  /// and wall_s columns (without them two runs with the same seeds write identical files).
  void open(const std::filesystem::path& path, const RunState& at, bool timing) {
    path_ = path;
    timing_ = timing;
    bool fresh = (at.step == 0 && at.evaluations == 0) || !std::filesystem::exists(path);
    if (!fresh) {
      const auto bytes = io::read_file(path);
      if (!bytes) throw Error("Trainer: cannot read " + path.string());
      const std::string_view text(bytes->data(), bytes->size());
      const std::string_view kept = metrics_prefix(text, at.metrics_bytes, path.string());
      if (kept.size() != text.size()) io::write_file_atomically(path, "Trainer", std::string(kept));
      bytes_ = static_cast<std::int64_t>(kept.size());
    }
    out_.open(path, fresh ? std::ios::trunc | std::ios::binary : std::ios::app | std::ios::binary);
    if (!out_) throw Error("Trainer: cannot write " + path.string());
    if (fresh) {
      bytes_ = 0;
      write(metrics_header() + '\n');
    }
  }
  /// Whether open() was called.
  bool is_open() const noexcept { return out_.is_open(); }
  /// The file's size: what a checkpoint records to trim the file to on resume.
  std::int64_t bytes() const noexcept { return bytes_; }

  void on_episode_end(const RunInfo& run, const EpisodeReport& e) override {
    if (!is_open()) return;
    MetricsRow row = common(run, e.dropped != nullptr ? "dropped" : "train");
    if (e.dropped == nullptr) {
      const EpisodeStats& s = e.stats;
      auto avg = [](double v, long n) { return n > 0 ? io::shortest_number(v / static_cast<double>(n)) : std::string(); };
      using C = MetricsColumn;
      row[C::episode_return] = io::shortest_number(e.episode_return);
      row[C::consistency_loss] = avg(s.consistency, s.updates);
      row[C::reward_loss] = avg(s.reward, s.updates);
      row[C::value_loss] = avg(s.value, s.updates);
      row[C::model_loss] = avg(s.model, s.updates);
      row[C::model_grad_norm] = avg(s.model_norm, s.updates);
      row[C::policy_loss] = avg(s.policy, s.policy_updates);
      row[C::policy_grad_norm] = avg(s.policy_norm, s.policy_updates);
      row[C::policy_std] = avg(s.policy_std, s.policy_updates);
      row[C::kl] = avg(s.kl, s.policy_updates);
      if (timing_) row[C::plan_ms] = avg(1000.0 * s.plan_seconds, s.plans);
    }
    write(row.line());
  }

  void on_evaluation(const RunInfo& run, const EvalReport& e) override {
    if (!is_open()) return;
    MetricsRow row = common(run, "eval");
    // An evaluation whose episodes were all dropped has no mean: empty fields.
    auto put = [&row](const EvalResult* r, MetricsColumn mean, MetricsColumn std) {
      if (r == nullptr || r->episodes == 0) return;
      row[mean] = io::shortest_number(r->mean);
      row[std] = io::shortest_number(r->std);
    };
    put(&e.mpc, MetricsColumn::eval_mpc_mean, MetricsColumn::eval_mpc_std);
    put(e.network, MetricsColumn::eval_policy_mean, MetricsColumn::eval_policy_std);
    write(row.line());
  }

 private:
  // The columns every row has.
  MetricsRow common(const RunInfo& run, const char* kind) const {
    using C = MetricsColumn;
    MetricsRow row;
    row[C::kind] = kind;
    row[C::step] = std::to_string(run.state.step);
    row[C::episode] = std::to_string(run.state.episode);
    row[C::kl_scale] = io::shortest_number(run.value_scale);
    row[C::skipped_updates] = std::to_string(run.skipped_updates);
    row[C::dropped_episodes] = std::to_string(run.state.dropped_episodes);
    row[C::restored_weights] = std::to_string(run.restored_weights);
    if (timing_) {
      row[C::steps_per_s] = io::shortest_number(run.steps_per_second());
      row[C::wall_s] = io::shortest_number(run.wall_seconds);
    }
    return row;
  }

  void write(const std::string& text) {
    out_ << text;
    out_.flush();
    if (!out_) throw Error("Trainer: writing " + path_.string() + " failed (disk full?)");
    bytes_ += static_cast<std::int64_t>(text.size());
  }

  std::filesystem::path path_;
  std::ofstream out_;
  std::int64_t bytes_ = 0;
  bool timing_ = true;
};

}  // namespace bmpc
