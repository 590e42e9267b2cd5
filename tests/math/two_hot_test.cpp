// Discrete regression: symlog, two-hot encoding and decoding, soft cross-entropy.

#include <catch2/catch.hpp>
#include <cmath>
#include <limits>
#include <type_traits>

#include "bmpc/math/two_hot.hpp"
#include "support/finite_difference.hpp"

using namespace bmpc;
using Catch::Matchers::WithinAbs;
using Catch::Matchers::WithinRel;

TEST_CASE("symlog and symexp are inverse and odd", "[math][two_hot]") {
  CHECK_THAT(symlog(1.0), WithinRel(0.6931471805599453, 1e-15));  // log 2
  CHECK_THAT(symlog(-3.0), WithinRel(-1.3862943611198906, 1e-15));  // -log 4
  CHECK(symlog(0.0) == 0.0);
  for (double x : {-1e6, -5.0, -1e-7, 0.3, 42.0, 2.2e4}) {
    CHECK_THAT(symexp(symlog(x)), WithinRel(x, 1e-12));
  }
}

TEST_CASE("two-hot encodes onto the two neighbouring support points", "[math][two_hot]") {
  const TwoHot<101> th;
  CHECK(th.bin_size() == Approx(0.2).epsilon(1e-15));
  // x = 1: symlog = log 2, position (log 2 + 10) / 0.2 = 53.4657…
  auto code = th.encode(1.0);
  CHECK(code.lower == 53);
  CHECK(code.upper == 54);
  CHECK_THAT(code.upper_weight, WithinRel(0.46573590279972166, 1e-12));
  // x = 0 lands exactly on the middle point.
  code = th.encode(0.0);
  CHECK(code.lower == 50);
  CHECK_THAT(code.upper_weight, WithinAbs(0.0, 1e-12));
  // Beyond the support: clamped to the end points; at vmax the zero weight wraps to bin 0.
  code = th.encode(1e30);
  CHECK(code.lower == 100);
  CHECK(code.upper == 0);
  CHECK(code.upper_weight == 0.0);
  code = th.encode(-1e30);
  CHECK(code.lower == 0);
  CHECK(code.upper_weight == 0.0);
}

TEST_CASE("two-hot decoding inverts encoding for sharp logits", "[math][two_hot]") {
  const TwoHot<101> th;
  for (double x : {-300.0, -2.5, 0.0, 0.7, 15.0, 2000.0}) {
    const auto code = th.encode(x);
    Eigen::Matrix<double, 101, 1> logits = Eigen::Matrix<double, 101, 1>::Constant(-1e3);
    // log of the two-hot weights: softmax reproduces the code exactly.
    logits(code.lower) = std::log(1.0 - code.upper_weight + 1e-300);
    if (code.upper_weight > 0) logits(code.upper) = std::log(code.upper_weight);
    CHECK_THAT(th.decode(logits), WithinRel(x, 1e-9) || WithinAbs(x, 1e-9));
  }
  // Uniform logits decode to the middle of the support (0).
  CHECK_THAT(th.decode(Eigen::Matrix<double, 101, 1>::Zero().eval()), WithinAbs(0.0, 1e-12));
}

TEMPLATE_TEST_CASE("batch decoding equals decoding column by column", "[math][two_hot]", float, double) {
  using S = TestType;
  const TwoHot<101> th;
  // Whole blocks of 16 columns and a remainder; columns far apart in level (each is
  // shifted by its own maximum), sharp and flat ones, and one NaN logit.
  for (const Eigen::Index n : {0, 1, 15, 16, 17, 40}) {
    Eigen::Matrix<S, 101, Eigen::Dynamic> logits = Eigen::Matrix<S, 101, Eigen::Dynamic>::Random(101, n);
    for (Eigen::Index j = 0; j < n; ++j) {
      logits.col(j) *= S(1 + j % 7 * 4);
      logits.col(j).array() += S(j % 3 == 0 ? 80 : (j % 3 == 1 ? -90 : 0));
    }
    if (n > 20) logits(50, 20) = std::numeric_limits<S>::quiet_NaN();
    Eigen::Matrix<S, 1, Eigen::Dynamic> batch(1, n);
    th.decode_batch(logits, batch);
    for (Eigen::Index j = 0; j < n; ++j) {
      const S one = th.decode(logits.col(j));
      if (n > 20 && j == 20) {
        CHECK(std::isnan(batch(0, j)));
      } else {
        const double tol = std::is_same_v<S, float> ? 1e-5 : 1e-12;
        CHECK_THAT(double(batch(0, j)), WithinRel(double(one), tol) || WithinAbs(double(one), tol));
      }
    }
  }
}

TEST_CASE("soft cross-entropy: value and gradient", "[math][two_hot][gradient]") {
  const TwoHot<101> th;
  Rng rng(3);
  Eigen::Matrix<double, 101, 1> logits;
  test::fill_normal(logits, rng, 2.0);
  for (double target : {-7.0, 0.0, 0.35, 123.0}) {
    INFO("target " << target);
    // Against the definition -Σ two_hot · log_softmax.
    const auto code = th.encode(target);
    const double lse = std::log((logits.array() - logits.maxCoeff()).exp().sum()) + logits.maxCoeff();
    const double expected = -((1 - code.upper_weight) * (logits(code.lower) - lse) +
                              code.upper_weight * (logits(code.upper) - lse));
    Eigen::Matrix<double, 101, 1> grad;
    CHECK_THAT(th.cross_entropy(logits, target, &grad), WithinRel(expected, 1e-13));
    const Eigen::VectorXd numeric =
        test::numerical_gradient([&] { return th.cross_entropy(logits, target); }, logits.data(), 101);
    CHECK(test::relative_error(grad, numeric) < 1e-6);
    CHECK_THAT(grad.sum(), WithinAbs(0.0, 1e-12));  // softmax and two-hot both sum to 1
  }
}

TEST_CASE("decode gradient matches finite differences", "[math][two_hot][gradient]") {
  const TwoHot<101> th;
  Rng rng(5);
  Eigen::Matrix<double, 101, 1> logits;
  test::fill_normal(logits, rng, 0.5);
  Eigen::Matrix<double, 101, 1> grad;
  th.decode_gradient(logits, grad);
  const Eigen::VectorXd numeric =
      test::numerical_gradient([&] { return th.decode(logits); }, logits.data(), 101);
  CHECK(test::relative_error(grad, numeric) < 1e-6);
}

TEST_CASE("two-hot loss, decode and gradients in float agree with double", "[math][two_hot]") {
  // The float path runs on 16-wide registers padded from 101 bins; the pad must add nothing.
  const TwoHot<101> th;
  Rng rng(8);
  Eigen::Matrix<double, 101, 1> logits;
  test::fill_normal(logits, rng, 2.0);
  logits(100) += 30.0;  // a dominant last bin, beside the pad
  const Eigen::Matrix<float, 101, 1> logits_f = logits.cast<float>();
  Eigen::Matrix<double, 101, 1> grad, dgrad;
  Eigen::Matrix<float, 101, 1> grad_f, dgrad_f;
  CHECK_THAT(th.cross_entropy(logits_f, 2.5f, &grad_f), WithinRel(th.cross_entropy(logits, 2.5, &grad), 1e-5));
  // The float logits themselves are rounded by up to 2e-6 at 32, and their softmax with them.
  CHECK((grad_f.cast<double>() - grad).cwiseAbs().maxCoeff() < 1e-5);
  CHECK_THAT(th.decode(logits_f), WithinRel(th.decode(logits), 1e-5));
  th.decode_gradient(logits, dgrad);
  th.decode_gradient(logits_f, dgrad_f);
  CHECK((dgrad_f.cast<double>() - dgrad).cwiseAbs().maxCoeff() < 1e-5 * (1.0 + dgrad.cwiseAbs().maxCoeff()));
}
