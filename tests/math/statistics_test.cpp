// Summaries with a 95 % confidence interval: Student's t quantiles and the interval;
// the duration histogram's quantiles.

#include <catch2/catch.hpp>

#include <algorithm>
#include <cmath>
#include <vector>

#include "bmpc/math/statistics.hpp"

using namespace bmpc;

TEST_CASE("Student's t 0.975 quantiles", "[math]") {
  CHECK(student_t_975(1) == Approx(12.7062).epsilon(1e-5));
  CHECK(student_t_975(2) == Approx(4.3027).epsilon(1e-4));
  CHECK(student_t_975(9) == Approx(2.2622).epsilon(1e-4));
  CHECK(student_t_975(30) == Approx(2.0423).epsilon(1e-4));
  // The expansion beyond the table: t(40) = 2.0211, t(60) = 2.0003, t(120) = 1.9799.
  CHECK(student_t_975(40) == Approx(2.0211).epsilon(1e-4));
  CHECK(student_t_975(60) == Approx(2.0003).epsilon(1e-4));
  CHECK(student_t_975(120) == Approx(1.9799).epsilon(1e-4));
  CHECK(student_t_975(31) < student_t_975(30));  // continues the table downwards
  CHECK(student_t_975(100000) == Approx(1.959988).epsilon(1e-6));  // z + (z³ + z) / (4 · 1e5)
  CHECK(std::isnan(student_t_975(0)));
}

TEST_CASE("a summary's mean, sample standard deviation and 95 % interval", "[math]") {
  const std::vector<double> returns = {810, 820, 830, 840, 850};
  const Summary s = summarize(returns);
  CHECK(s.n == 5);
  CHECK(s.mean == Approx(830));
  CHECK(s.std == Approx(std::sqrt(250.0)));  // (400 + 100 + 0 + 100 + 400) / 4
  const double half = 2.7764451 * std::sqrt(250.0) / std::sqrt(5.0);
  CHECK(s.ci_low == Approx(830 - half));
  CHECK(s.ci_high == Approx(830 + half));
  // One measurement has no spread and no interval; none has no mean.
  const Summary one = summarize(std::vector<double>{42.0});
  CHECK(one.mean == 42.0);
  CHECK(one.std == 0.0);
  CHECK(one.ci_low == 42.0);
  CHECK(one.ci_high == 42.0);
  CHECK(std::isnan(summarize(std::vector<double>{}).mean));
}

TEST_CASE("the duration histogram's quantiles are within 1 % above the exact ones", "[math]") {
  DurationHistogram h;
  CHECK(h.count() == 0);
  CHECK(h.quantile(0.5) == 0.0);
  // 10,000 periods around 20 ms with a tail to 80 ms, in an order of their own.
  std::vector<double> v;
  for (int i = 0; i < 10000; ++i) v.push_back(0.02 + 1e-6 * ((i * 7919) % 10000) + (i % 500 == 0 ? 0.06 : 0.0));
  double sum = 0;
  for (double x : v) {
    h.add(x);
    sum += x;
  }
  h.add(std::nan(""));  // ignored
  h.add(-1.0);
  CHECK(h.count() == 10000);
  CHECK(h.mean() == Approx(sum / 10000).epsilon(1e-12));
  std::sort(v.begin(), v.end());
  CHECK(h.min() == v.front());
  CHECK(h.max() == v.back());
  for (double q : {0.01, 0.5, 0.9, 0.99, 0.999, 1.0}) {
    INFO("q " << q);
    const double exact = v[static_cast<std::size_t>(std::ceil(q * 10000)) - 1];
    CHECK(h.quantile(q) >= exact * (1 - 1e-12));  // a bucket's edge, up to rounding
    CHECK(h.quantile(q) <= exact * 1.01 * (1 + 1e-12));
  }
  // Beyond the buckets' range: the first and last hold them; the extremes stay exact.
  DurationHistogram wide;
  wide.add(1e-9);
  wide.add(5000.0);
  CHECK(wide.quantile(0.5) == Approx(1.01e-6));
  CHECK(wide.quantile(1.0) == 5000.0);
}
