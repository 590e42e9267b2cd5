// The policy's Gaussian maths: log-std squashing, KL, scaled entropy and their gradients.

#include <catch2/catch.hpp>

#include "bmpc/math/gaussian.hpp"
#include "support/finite_difference.hpp"

using namespace bmpc;
using Catch::Matchers::WithinAbs;
using Catch::Matchers::WithinRel;

TEST_CASE("log-std squashing maps onto [lo, hi]", "[math][gaussian]") {
  const LogStdBounds bounds{-3.0, 1.0};
  CHECK(bounds.squash(0.0) == -1.0);  // the midpoint
  CHECK_THAT(bounds.squash(0.5), WithinRel(-0.07576568547998042, 1e-14));
  CHECK_THAT(bounds.squash(50.0), WithinAbs(1.0, 1e-15));
  CHECK_THAT(bounds.squash(-50.0), WithinAbs(-3.0, 1e-15));
  double s = 0.3;
  const Eigen::VectorXd numeric = test::numerical_gradient([&] { return bounds.squash(s); }, &s, 1);
  CHECK_THAT(bounds.squash_derivative(0.3), WithinRel(numeric[0], 1e-8));
  CHECK_THROWS_AS((LogStdBounds{1.0, 1.0}.validate()), ConfigError);
}

TEST_CASE("KL between normals: value and gradients", "[math][gaussian][gradient]") {
  // KL(N(0.5, 0.5²) ‖ N(0, 1)) = ½ (0.25 + 0.25 - 1 - log 0.25).
  CHECK_THAT(kl_normal(0.5, std::log(0.5), 0.0, 1.0), WithinRel(0.4431471805599453, 1e-14));
  CHECK_THAT(kl_normal(0.3, std::log(0.7), 0.3, 0.7), WithinAbs(0.0, 1e-15));
  double mu = 0.2, log_std = -0.4;
  const double mu_q = -0.5, std_q = 0.8;
  const Eigen::VectorXd d_mu =
      test::numerical_gradient([&] { return kl_normal(mu, log_std, mu_q, std_q); }, &mu, 1);
  const Eigen::VectorXd d_ls =
      test::numerical_gradient([&] { return kl_normal(mu, log_std, mu_q, std_q); }, &log_std, 1);
  CHECK_THAT(kl_normal_grad_mu(mu, mu_q, std_q), WithinRel(d_mu[0], 1e-8));
  CHECK_THAT(kl_normal_grad_log_std(log_std, std_q), WithinRel(d_ls[0], 1e-8));
}

TEST_CASE("scaled entropy ≈ -A log p, gradient through the ratio", "[math][gaussian][gradient]") {
  const int a = 6;
  CHECK_THAT(scaled_entropy(-4.0, a), WithinRel(24.0, 1e-8));
  double lp = -3.3;
  // ∂/∂log σ_i = -∂/∂lp.
  const Eigen::VectorXd d = test::numerical_gradient([&] { return scaled_entropy(lp, a); }, &lp, 1);
  CHECK_THAT(scaled_entropy_grad_log_std(-3.3, a), WithinRel(-d[0], 1e-8));
  CHECK_THAT(scaled_entropy_grad_log_std(-3.3, a), WithinRel(6.0, 1e-7));
}
