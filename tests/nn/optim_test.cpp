// Adam, global-norm clipping and Polyak averaging against hand-computed steps.

#include <catch2/catch.hpp>

#include "bmpc/nn.hpp"

using namespace bmpc;
using namespace bmpc::nn;
using Catch::Matchers::WithinRel;

TEST_CASE("Adam follows PyTorch's update", "[nn][adam]") {
  // θ = 1, lr 0.1, gradients 0.5 then -0.25.
  // Step 1: m = 0.05, v = 2.5e-4, θ = 1 - (0.1 / 0.1) · 0.05 / (sqrt(2.5e-4 / 1e-3) + 1e-8).
  // Step 2: m = 0.02, v = 3.1225e-4, θ -= (0.1 / 0.19) · 0.02 / (sqrt(3.1225e-4 / 1.999e-3) + 1e-8).
  AdamConfig config{.lr = 0.1};
  AdamState<double> state(1);
  Arena<double> theta(1), grad(1);
  theta << 1.0;
  grad << 0.5;
  adam_step<double>(config, state, theta, grad);
  CHECK_THAT(theta[0], WithinRel(0.900000002, 1e-15));
  CHECK_THAT(state.exp_avg[0], WithinRel(0.05, 1e-15));
  CHECK_THAT(state.exp_avg_sq[0], WithinRel(2.5e-4, 1e-15));
  grad << -0.25;
  adam_step<double>(config, state, theta, grad);
  CHECK_THAT(theta[0], WithinRel(0.8733662987078463, 1e-14));
  CHECK_THAT(state.exp_avg_sq[0], WithinRel(3.1225e-4, 1e-14));
  CHECK(state.step == 2);

  SECTION("eps is per group: a larger eps damps a small gradient's step") {
    AdamState<double> small_eps(1), large_eps(1);
    Arena<double> a(1), b(1), g(1);
    a << 0.0;
    b << 0.0;
    g << 1e-6;
    adam_step<double>(AdamConfig{.lr = 1.0, .eps = 1e-8}, small_eps, a, g);
    adam_step<double>(AdamConfig{.lr = 1.0, .eps = 1e-5}, large_eps, b, g);
    // Step = lr · |g| / (|g| + eps).
    CHECK_THAT(-a[0], WithinRel(1e-6 / (1e-6 + 1e-8), 1e-9));
    CHECK_THAT(-b[0], WithinRel(1e-6 / (1e-6 + 1e-5), 1e-9));
  }
  CHECK_THROWS_AS((AdamConfig{.beta1 = 1.0}.validate()), ConfigError);
  CHECK_THROWS_AS((AdamConfig{.eps = 0.0}.validate()), ConfigError);
}

TEST_CASE("global-norm clipping scales by min(1, max / (norm + 1e-6))", "[nn][clip]") {
  Arena<double> a(2), b(1);
  a << 3.0, 0.0;
  b << 4.0;  // global norm 5 across both arenas
  const double norm = clip_grad_norm<double>({a, b}, 1.0);
  CHECK(norm == 5.0);
  const double coef = 1.0 / (5.0 + 1e-6);
  CHECK_THAT(a[0], WithinRel(3.0 * coef, 1e-15));
  CHECK_THAT(b[0], WithinRel(4.0 * coef, 1e-15));
  CHECK(clip_coefficient(5.0, 1.0) == coef);

  Arena<double> c(2);
  c << 0.3, 0.4;
  CHECK(clip_grad_norm<double>({c}, 20.0) == Approx(0.5).epsilon(1e-15));
  CHECK(c[0] == 0.3);  // below the limit: untouched
  CHECK(c[1] == 0.4);
}

TEST_CASE("Polyak averaging moves the target by tau", "[nn][polyak]") {
  Arena<double> target(3), source(3);
  target << 1.0, -2.0, 0.5;
  source << 3.0, -2.0, 0.0;
  polyak_update<double>(target, source, 0.01);
  CHECK_THAT(target[0], WithinRel(1.02, 1e-15));
  CHECK(target[1] == -2.0);
  CHECK_THAT(target[2], WithinRel(0.495, 1e-15));
}
