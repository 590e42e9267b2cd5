// Initialisation statistics (docs/algorithm.md §1.4).

#include <catch2/catch.hpp>
#include <cmath>

#include "bmpc/nn.hpp"

using namespace bmpc;
using namespace bmpc::nn;
using Catch::Matchers::WithinAbs;
using Catch::Matchers::WithinRel;

namespace {
using Net = Mlp<float, NormedLinear<256, 512>, NormedLinear<512, 512>, Linear<512, 101>>;

Eigen::ArrayXd tensor(const Arena<float>& p, const char* name) {
  for (const auto& t : Net::tensors()) {
    if (t.name == name) return p.segment(t.offset, t.size()).cast<double>().array();
  }
  FAIL("no tensor " << name);
  return {};
}
}  // namespace

TEST_CASE("default initialisation: truncated normal weights, zero biases, unit gains",
          "[nn][init]") {
  Net net;
  Rng rng(11);
  Arena<float> p = Net::make_arena();
  net.init(p.data(), rng);
  const Eigen::ArrayXd w = tensor(p, "layer1.linear.weight");
  const double mean = w.mean();
  const double std = std::sqrt((w - mean).square().mean());
  CHECK_THAT(mean, WithinAbs(0.0, 1e-3));
  CHECK_THAT(std, WithinRel(0.02, 0.01));  // 262144 samples: std error ≈ 0.14 %
  CHECK(w.abs().maxCoeff() <= 2.0);
  CHECK(tensor(p, "layer0.linear.bias").isZero(0));
  CHECK((tensor(p, "layer0.ln.weight") == 1.0).all());
  CHECK(tensor(p, "layer1.ln.bias").isZero(0));
  CHECK(tensor(p, "layer2.linear.weight").abs().maxCoeff() > 0.0);

  SECTION("same seed, same parameters") {
    Rng again(11);
    Arena<float> q = Net::make_arena();
    net.init(q.data(), again);
    CHECK(p == q);
  }
  SECTION("zeroed last layer") {
    Rng r(1);
    Arena<float> q = Net::make_arena();
    net.init(q.data(), r, InitOptions{.last_layer = LastLayer::zero});
    CHECK(tensor(q, "layer2.linear.weight").isZero(0));
    CHECK(tensor(q, "layer2.linear.bias").isZero(0));
    CHECK(!tensor(q, "layer1.linear.weight").isZero(0));
  }
}

TEST_CASE("the truncation bound holds and shapes the distribution", "[nn][init]") {
  // N(0, 1) cut to ±0.5 has variance 1 - 2aφ(a) / (2Φ(a) - 1) = 0.0805891546 at a = 0.5.
  Rng rng(2);
  double sum = 0.0, sum_sq = 0.0, max_abs = 0.0;
  const int n = 200000;
  for (int i = 0; i < n; ++i) {
    const double x = truncated_normal(rng, 1.0, 0.5);
    sum += x;
    sum_sq += x * x;
    max_abs = std::max(max_abs, std::abs(x));
  }
  CHECK(max_abs <= 0.5);
  CHECK_THAT(sum / n, WithinAbs(0.0, 3e-3));
  CHECK_THAT(sum_sq / n, WithinRel(0.0805891546, 0.01));
  CHECK_THROWS_AS((InitOptions{.std = 0.0}.validate()), ConfigError);
}

TEST_CASE("PyTorch-default initialisation (the reference value nets)", "[nn][init]") {
  Net net;
  Rng rng(4);
  Arena<float> p = Net::make_arena();
  net.init(p.data(), rng,
           InitOptions{.scheme = InitScheme::torch_default, .last_layer = LastLayer::zero_weight});
  const double limit0 = 1.0 / std::sqrt(256.0);
  const Eigen::ArrayXd w0 = tensor(p, "layer0.linear.weight");
  CHECK(w0.abs().maxCoeff() <= limit0);
  CHECK(w0.abs().maxCoeff() > 0.95 * limit0);
  // U(±l) has standard deviation l / √3.
  CHECK_THAT(std::sqrt(w0.square().mean()), WithinRel(limit0 / std::sqrt(3.0), 0.01));
  CHECK(tensor(p, "layer0.linear.bias").abs().maxCoeff() > 0.0);
  CHECK(tensor(p, "layer2.linear.weight").isZero(0));
  const Eigen::ArrayXd b2 = tensor(p, "layer2.linear.bias");
  CHECK(b2.abs().maxCoeff() <= 1.0 / std::sqrt(512.0));
  CHECK(b2.abs().maxCoeff() > 0.0);
}
