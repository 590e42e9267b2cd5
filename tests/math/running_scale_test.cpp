// The running percentile scale against hand-computed percentiles.

#include <catch2/catch.hpp>

#include "bmpc/math/running_scale.hpp"

using namespace bmpc;
using Catch::Matchers::WithinRel;

TEST_CASE("running scale: percentiles, floor and EMA", "[math][scale]") {
  // Values 0..20 sorted: P5 at position 1.0 = 1, P95 at 19.0 = 19; range 18.
  std::vector<double> x(21);
  for (int i = 0; i < 21; ++i) x[static_cast<std::size_t>(i)] = 20 - i;  // unsorted input
  RunningScale<double> scale;
  CHECK(scale.value() == 1.0);
  auto step = scale.update(x.data(), x.size());
  CHECK(step.low == 1.0);
  CHECK(step.high == 19.0);
  CHECK_FALSE(step.floor_active);
  CHECK_THAT(scale.value(), WithinRel(1.0 + 0.01 * (18.0 - 1.0), 1e-15));

  // Interpolation: 4 values, P5 at position 0.15, P95 at 2.85.
  std::vector<double> y{0.0, 10.0, 20.0, 30.0};
  RunningScale<double> s2;
  step = s2.update(y.data(), y.size());
  CHECK_THAT(step.low, WithinRel(1.5, 1e-14));
  CHECK_THAT(step.high, WithinRel(28.5, 1e-14));

  // Narrow range: the floor of 1 applies, S moves towards 1.
  std::vector<double> z{0.1, 0.2, 0.3};
  RunningScale<double> s3;
  s3.set_value(2.0);
  step = s3.update(z.data(), z.size());
  CHECK(step.floor_active);
  CHECK(step.clamped == 1.0);
  CHECK_THAT(s3.value(), WithinRel(2.0 + 0.01 * (1.0 - 2.0), 1e-15));

  // A strided read (row 0 of a column-major matrix).
  std::vector<double> m{5.0, -1.0, 1.0, -1.0};
  RunningScale<double> s4;
  step = s4.update(m.data(), 2, 2);
  CHECK(step.low == Approx(1.2));
  CHECK_THROWS_AS(RunningScale<double>({.tau = 0.0}), ConfigError);
}
