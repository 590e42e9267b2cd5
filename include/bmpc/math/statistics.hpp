#pragma once
/// \file
/// \brief Summaries of repeated measurements (evaluation returns, seeds): mean, sample
/// standard deviation and the 95 % confidence interval of the mean (Student's t); and
/// the quantiles of many durations in fixed memory (DurationHistogram).

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <span>

namespace bmpc {

/// The 0.975 quantile of Student's t distribution with `df` degrees of freedom (≥ 1): the
/// half-width of a two-sided 95 % interval in standard errors. Tabulated to 30 degrees of
/// freedom, beyond by the Cornish-Fisher expansion around the normal quantile (error
/// below 1e-4 there).
inline double student_t_975(int df) {
  static constexpr double table[30] = {12.7062047, 4.3026527, 3.1824463, 2.7764451, 2.5705818, 2.4469119,
                                       2.3646243,  2.3060041, 2.2621572, 2.2281389, 2.2009852, 2.1788128,
                                       2.1603687,  2.1447867, 2.1314495, 2.1199053, 2.1098156, 2.1009220,
                                       2.0930241,  2.0859634, 2.0796138, 2.0738731, 2.0686576, 2.0638986,
                                       2.0595386,  2.0555294, 2.0518305, 2.0484071, 2.0452296, 2.0422725};
  if (df < 1) return std::nan("");
  if (df <= 30) return table[df - 1];
  const double z = 1.959963984540054, v = df, z2 = z * z;
  return z + z * (z2 + 1) / (4 * v) + z * ((5 * z2 + 16) * z2 + 3) / (96 * v * v) +
         z * (((3 * z2 + 19) * z2 + 17) * z2 - 15) / (384 * v * v * v);
}

/// Mean, sample standard deviation (n − 1) and the 95 % confidence interval of the mean.
struct Summary {
  int n = 0;          ///< measurements
  double mean = 0;    ///< their mean (NaN when n = 0)
  double std = 0;     ///< sample standard deviation (0 when n = 1)
  double ci_low = 0;  ///< mean − t(0.975, n − 1) · std / √n (the mean when n = 1: no interval)
  double ci_high = 0; ///< mean + t(0.975, n − 1) · std / √n
};

/// The Summary of `values`.
inline Summary summarize(std::span<const double> values) {
  Summary s;
  s.n = static_cast<int>(values.size());
  if (s.n == 0) {
    s.mean = s.std = s.ci_low = s.ci_high = std::nan("");
    return s;
  }
  for (double x : values) s.mean += x;
  s.mean /= s.n;
  if (s.n > 1) {
    for (double x : values) s.std += (x - s.mean) * (x - s.mean);
    s.std = std::sqrt(s.std / (s.n - 1));
  }
  const double half = s.n > 1 ? student_t_975(s.n - 1) * s.std / std::sqrt(static_cast<double>(s.n)) : 0.0;
  s.ci_low = s.mean - half;
  s.ci_high = s.mean + half;
  return s;
}

/// \brief Quantiles of durations (e.g. a control loop's periods) in fixed memory: buckets
/// 1 % wide on a log scale from 1 µs to about 1000 s, so that a quantile is within 1 %
/// (above) of the exact one; the count, mean, minimum and maximum are exact. add() does
/// not allocate, so a real-time loop may call it.
class DurationHistogram {
 public:
  /// Adds one duration in seconds (below 1 µs counts in the first bucket, above the last
  /// in the last; a non-finite or negative one is ignored).
  void add(double seconds) noexcept {
    if (!(seconds >= 0.0) || !std::isfinite(seconds)) return;
    ++counts_[bucket(seconds)];
    ++n_;
    sum_ += seconds;
    min_ = n_ == 1 ? seconds : std::min(min_, seconds);
    max_ = std::max(max_, seconds);
  }
  /// Durations added.
  std::int64_t count() const noexcept { return n_; }
  /// Their mean (0 when none).
  double mean() const noexcept { return n_ > 0 ? sum_ / static_cast<double>(n_) : 0.0; }
  /// The shortest (0 when none).
  double min() const noexcept { return min_; }
  /// The longest (0 when none).
  double max() const noexcept { return max_; }
  /// The `q` quantile (q in [0, 1]; NaN reads as the median): the upper edge of the bucket that holds it, within
  /// the minimum and the maximum (the maximum in the last bucket); 0 when none.
  double quantile(double q) const noexcept {
    if (n_ == 0) return 0.0;
    if (std::isnan(q)) q = 0.5;
    const auto rank = static_cast<std::int64_t>(std::ceil(std::clamp(q, 0.0, 1.0) * static_cast<double>(n_)));
    std::int64_t seen = 0;
    for (int b = 0; b < kBuckets; ++b) {
      seen += counts_[static_cast<std::size_t>(b)];
      if (seen < std::max<std::int64_t>(rank, 1)) continue;
      return b == kBuckets - 1 ? max_ : std::clamp(kMin * std::pow(kRatio, b + 1), min_, max_);
    }
    return max_;
  }

 private:
  static constexpr double kMin = 1e-6, kRatio = 1.01;
  static constexpr int kBuckets = 2100;  // 1.01^2100 · 1 µs ≈ 1200 s

  static int bucket(double seconds) noexcept {
    if (seconds <= kMin) return 0;
    const double b = std::floor(std::log(seconds / kMin) / std::log(kRatio));
    return static_cast<int>(std::min(b, static_cast<double>(kBuckets - 1)));
  }

  std::array<std::int64_t, kBuckets> counts_{};
  std::int64_t n_ = 0;
  double sum_ = 0, min_ = 0, max_ = 0;
};

}  // namespace bmpc
