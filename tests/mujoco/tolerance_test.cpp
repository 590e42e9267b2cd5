// dm_control's tolerance function: every sigmoid meets its two defining points, and the
// short forms the facts sheet uses agree with the general definition.

#include <catch2/catch.hpp>

#include <cmath>
#include <stdexcept>

#include "dmc/tolerance.hpp"

using dmc::Sigmoid;
using dmc::tolerance;

TEST_CASE("tolerance is 1 inside the bounds, both ends included, and an indicator without margin") {
  CHECK(tolerance(0.0) == 1.0);
  CHECK(tolerance(0.3, {0.3, 0.5}) == 1.0);
  CHECK(tolerance(0.5, {0.3, 0.5}) == 1.0);
  CHECK(tolerance(0.2999, {0.3, 0.5}) == 0.0);
  CHECK(tolerance(0.5001, {0.3, 0.5}) == 0.0);
  CHECK(tolerance(1e9, {10.0, dmc::kInfinity}) == 1.0);
}

TEST_CASE("every sigmoid is 1 at the bound and value_at_margin one margin out, on both sides") {
  const Sigmoid all[] = {Sigmoid::gaussian, Sigmoid::hyperbolic, Sigmoid::long_tail,  Sigmoid::reciprocal,
                         Sigmoid::cosine,   Sigmoid::linear,     Sigmoid::quadratic, Sigmoid::tanh_squared};
  for (Sigmoid s : all) {
    for (double v : {0.1, 0.5, 0.9}) {
      INFO("sigmoid " << static_cast<int>(s) << ", value_at_margin " << v);
      CHECK(tolerance(1.0 + 2.0, {-1.0, 1.0}, 2.0, s, v) == Approx(v).epsilon(1e-12));
      CHECK(tolerance(-1.0 - 2.0, {-1.0, 1.0}, 2.0, s, v) == Approx(v).epsilon(1e-12));
      // Monotone between the bound and the margin.
      const double a = tolerance(1.5, {-1.0, 1.0}, 2.0, s, v), b = tolerance(2.5, {-1.0, 1.0}, 2.0, s, v);
      CHECK(1.0 > a);
      CHECK(a > b);
      CHECK(b > v);
    }
  }
}

TEST_CASE("the facts sheet's short forms") {
  for (double d : {0.0, 0.3, 1.0, 1.7, 3.0}) {
    CHECK(tolerance(2.0 * d, {}, 2.0) == Approx(std::pow(0.1, d * d)).epsilon(1e-12));  // gaussian, v 0.1
  }
  for (double x : {-1.0, 0.0, 2.5, 5.0, 9.99, 10.0, 30.0}) {
    const double clip = std::clamp(x / 10.0, 0.0, 1.0);
    CHECK(tolerance(x, {10.0, dmc::kInfinity}, 10.0, Sigmoid::linear, 0.0) == Approx(clip).margin(1e-12));
    CHECK(tolerance(x, {10.0, dmc::kInfinity}, 5.0, Sigmoid::linear, 0.5) == Approx(clip).margin(1e-12));
  }
  for (double u : {-1.5, -1.0, -0.5, 0.0, 0.7, 1.0}) {
    CHECK(tolerance(u, {}, 1.0, Sigmoid::quadratic, 0.0) == Approx(std::max(0.0, 1.0 - u * u)).margin(1e-12));
  }
  // The cosine and linear sigmoids reach 0 beyond their reach.
  CHECK(tolerance(5.0, {}, 1.0, Sigmoid::linear, 0.0) == 0.0);
  CHECK(tolerance(5.0, {}, 1.0, Sigmoid::cosine, 0.0) == 0.0);
}

TEST_CASE("impossible tolerance parameters are rejected") {
  CHECK_THROWS_AS(tolerance(2.0, {1.0, 0.0}), std::invalid_argument);
  CHECK_THROWS_AS(tolerance(2.0, {}, -1.0), std::invalid_argument);
  CHECK_THROWS_AS(tolerance(2.0, {}, 1.0, Sigmoid::gaussian, 0.0), std::invalid_argument);
  CHECK_THROWS_AS(tolerance(2.0, {}, 1.0, Sigmoid::linear, 1.0), std::invalid_argument);
  CHECK_NOTHROW(tolerance(2.0, {}, 1.0, Sigmoid::linear, 0.0));
}
