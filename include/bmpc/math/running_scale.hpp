#pragma once
/// \file
/// \brief The running percentile scale of the policy loss (docs/algorithm.md §4):
/// S ← S + τ (max(P95 - P5, 1) - S).

#include <algorithm>
#include <cmath>
#include <vector>

#include "bmpc/core/error.hpp"
#include "bmpc/core/macros.hpp"

namespace bmpc {

/// \brief An exponential moving average of a batch's 5th–95th percentile range, floored.
/// \tparam S scalar type of the values and the scale
template <typename S>
class RunningScale {
 public:
  /// \brief Rate, floor, initial value and percentile range of the scale.
  struct Options {
    double tau = 0.01;              ///< τ, the moving-average rate, in (0, 1]
    double floor = 1.0;             ///< lower bound on the range, > 0
    double initial = 1.0;           ///< scale before the first update, > 0
    double low_percentile = 5.0;    ///< lower percentile of the range, ≥ 0
    double high_percentile = 95.0;  ///< upper percentile, above the lower one and ≤ 100

    /// Throws ConfigError unless every option is in its range.
    void validate() const {
      if (!(tau > 0.0 && tau <= 1.0)) throw ConfigError("RunningScale: tau must be in (0, 1]");
      if (!(floor > 0.0)) throw ConfigError("RunningScale: floor must be > 0");
      if (!(initial > 0.0)) throw ConfigError("RunningScale: initial value must be > 0");
      if (!(0.0 <= low_percentile && low_percentile < high_percentile &&
            high_percentile <= 100.0)) {
        throw ConfigError("RunningScale: need 0 <= low percentile < high percentile <= 100");
      }
    }
  };

  /// What one update saw.
  struct Step {
    /// \var before
    /// \brief the scale before the update
    /// \var low
    /// \brief the batch's low percentile
    /// \var high
    /// \brief the batch's high percentile
    /// \var range
    /// \brief high - low
    /// \var clamped
    /// \brief the range, or the floor when the range does not exceed it
    /// \var after
    /// \brief the scale after the update
    S before, low, high, range, clamped, after;
    bool floor_active;  ///< the floor replaced the range
  };

  /// Starts at `options.initial`, with room to sort `capacity` values without allocating;
  /// throws ConfigError on invalid options.
  explicit RunningScale(const Options& options = {}, std::size_t capacity = 0)
      : options_((options.validate(), options)), value_(static_cast<S>(options.initial)) {
    sorted_.reserve(capacity);
  }

  /// The current scale S.
  S value() const noexcept { return value_; }
  /// Sets the scale, e.g. when loading a checkpoint.
  void set_value(S v) noexcept { value_ = v; }
  /// The stored scale itself, for state visitors (bmpc/io/state.hpp).
  S& storage() noexcept { return value_; }
  /// The stored scale itself, for state visitors.
  const S& storage() const noexcept { return value_; }
  /// The options given at construction.
  const Options& options() const noexcept { return options_; }

  /// The p-th percentile of sorted values by linear interpolation at p · (n - 1) / 100
  /// (the position in double precision, the interpolation in S).
  static S percentile(const std::vector<S>& sorted, double p) noexcept {
    const std::size_t n = sorted.size();
    const double pos = p * static_cast<double>(n - 1) / 100.0;
    const std::size_t lo = static_cast<std::size_t>(std::floor(pos));
    const std::size_t hi = std::min(lo + 1, n - 1);
    const S w = static_cast<S>(pos - static_cast<double>(lo));
    return sorted[lo] * (S(1) - w) + sorted[hi] * w;
  }

  /// Updates the scale from n values read with a stride (no allocation once the
  /// capacity given at construction covers n).
  Step update(const S* values, std::size_t n, std::size_t stride = 1) {
    BMPC_ASSERT(n > 0, "RunningScale::update: no values");
    sorted_.resize(n);
    for (std::size_t i = 0; i < n; ++i) sorted_[i] = values[i * stride];
    std::sort(sorted_.begin(), sorted_.end());
    Step step{};
    step.before = value_;
    step.low = percentile(sorted_, options_.low_percentile);
    step.high = percentile(sorted_, options_.high_percentile);
    step.range = step.high - step.low;
    const S floor = static_cast<S>(options_.floor);
    step.floor_active = !(step.range > floor);
    step.clamped = step.floor_active ? floor : step.range;
    value_ += static_cast<S>(options_.tau) * (step.clamped - value_);
    step.after = value_;
    return step;
  }

 private:
  Options options_;
  S value_;
  std::vector<S> sorted_;
};

}  // namespace bmpc
