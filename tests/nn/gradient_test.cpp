// Finite-difference checks (double precision) of every layer's backward and of a full
// three-layer NormedLinear MLP ending in SimNorm: input gradient and every parameter.

#include <catch2/catch.hpp>

#include "bmpc/nn.hpp"
#include "support/finite_difference.hpp"

using namespace bmpc;
using namespace bmpc::nn;

namespace {

constexpr double kTolerance = 1e-6;

// L = Σ c ⊙ layer(x); dL/dy = c.
template <typename Layer>
void check_layer(const Layer& layer, Index batch, std::uint64_t seed, double input_std = 1.5) {
  constexpr int in = Layer::in_dim;
  constexpr int out = Layer::out_dim;
  Rng rng(seed);
  Arena<double> params(Layer::param_count);
  test::fill_normal(params, rng, 0.5);
  // LayerNorm gains near 1 keep the check representative of real networks.
  Layer::for_each_tensor([&](const char* name, Index offset, Index rows, Index cols) {
    if (std::string(name) == "ln.weight") params.segment(offset, rows * cols).array() += 1.0;
  });
  Batch<double, in> x(in, batch);
  test::fill_normal(x, rng, input_std);
  Batch<double, out> c(out, batch);
  test::fill_normal(c, rng);

  typename Layer::template Tape<double> tape;
  Batch<double, out> y(out, batch);
  layer.template forward_train<double>(params.data(), x, y, tape, rng);
  Arena<double> grads = Arena<double>::Zero(Layer::param_count);
  Batch<double, in> dx(in, batch);
  BatchRef<double, in> dx_ref(dx);
  layer.template backward<double>(params.data(), x, y, tape, c, grads.data(), &dx_ref);

  auto loss = [&] {
    Batch<double, out> yy(out, batch);
    layer.template forward<double>(params.data(), x, yy);
    return (c.array() * yy.array()).sum();
  };
  const Eigen::VectorXd dx_num = test::numerical_gradient(loss, x.data(), x.size());
  CHECK(test::relative_error(dx.reshaped(), dx_num) < kTolerance);
  if constexpr (Layer::param_count > 0) {
    Layer::for_each_tensor([&](const char* name, Index offset, Index rows, Index cols) {
      INFO("tensor " << name);
      const Eigen::VectorXd num =
          test::numerical_gradient(loss, params.data() + offset, rows * cols);
      CHECK(test::relative_error(grads.segment(offset, rows * cols), num) < kTolerance);
    });
  }
}

}  // namespace

TEMPLATE_TEST_CASE("layer backward matches finite differences", "[nn][gradient]",
                   (Linear<6, 5>), (LayerNorm<9>), (MishLayer<7>), (SimNormLayer<16, 8>),
                   (SimNormLayer<12, 4>), (NormedLinear<6, 9>),
                   (NormedLinear<5, 16, SimNorm<8>>), (NormedLinear<7, 4, Identity>)) {
  const Index batch = GENERATE(1, 7, 19);  // 19: LayerNorm's blocks of columns and a part block
  INFO("batch " << batch);
  check_layer(TestType{}, batch, 100 + static_cast<std::uint64_t>(batch));
}

TEST_CASE("Mish backward holds for large and very negative inputs", "[nn][gradient]") {
  // The n / (n + 2) form caps eˣ at x = 20; check derivatives on both sides of it.
  check_layer(MishLayer<7>{}, 3, 7, 15.0);
}

TEST_CASE("three-layer NormedLinear MLP ending in SimNorm matches finite differences",
          "[nn][gradient]") {
  using Net = Mlp<double, NormedLinear<7, 12>, NormedLinear<12, 10>,
                  NormedLinear<10, 16, SimNorm<8>>>;
  const Index batch = GENERATE(1, 7);
  INFO("batch " << batch);
  Net net;
  Rng rng(42 + static_cast<std::uint64_t>(batch));
  Arena<double> params(Net::param_count);
  test::fill_normal(params, rng, 0.4);
  Batch<double, 7> x(7, batch);
  test::fill_normal(x, rng, 1.0);
  Batch<double, 16> c(16, batch);
  test::fill_normal(c, rng);

  typename Net::Tape tape;
  net.forward_train(params.data(), x, tape, rng);
  Arena<double> grads = Net::make_arena();
  Batch<double, 7> dx(7, batch);
  net.backward(params.data(), tape, c, grads.data(), dx);

  auto loss = [&] { return (c.array() * net.forward(params.data(), x).array()).sum(); };
  CHECK(test::relative_error(dx.reshaped(), test::numerical_gradient(loss, x.data(), x.size())) <
        kTolerance);
  Net::for_each_tensor([&](const TensorInfo& t) {
    INFO("tensor " << t.name);
    const Eigen::VectorXd num = test::numerical_gradient(loss, params.data() + t.offset, t.size());
    CHECK(test::relative_error(grads.segment(t.offset, t.size()), num) < kTolerance);
  });

  SECTION("backward accumulates into the gradient arena") {
    Arena<double> twice = grads;
    net.backward(params.data(), tape, c, twice.data());
    CHECK((twice - 2.0 * grads).norm() <= 1e-12 * grads.norm());
  }
}
