#pragma once
/// \file
/// \brief Summaries of repeated measurements (evaluation returns, seeds): mean, sample
/// standard deviation and the 95 % confidence interval of the mean (Student's t).

#include <cmath>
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

}  // namespace bmpc
