// Forward values of LayerNorm, Mish, SimNorm and Linear against hand-computed numbers, and
// NormedLinear against its parts one after another.

#include <catch2/catch.hpp>
#include <cmath>
#include <limits>

#include "bmpc/nn.hpp"
#include "support/finite_difference.hpp"

using namespace bmpc;
using namespace bmpc::nn;
using Catch::Matchers::WithinAbs;
using Catch::Matchers::WithinRel;

TEST_CASE("Mish matches x tanh(log(1 + e^x))", "[nn][mish]") {
  // Reference values: x * tanh(log1p(exp(x))) in double precision.
  const double x[] = {-3.0, -1.0, 0.0, 0.5, 1.0, 5.0, 25.0};
  const double expected[] = {-0.1456474612756246, -0.30340146137410895, 0.0,
                             0.3752452113048951,  0.8650983882673103,   4.999552077529406,
                             25.0};
  Batch<double, 7> in(7, 1), out(7, 1);
  for (int i = 0; i < 7; ++i) in(i, 0) = x[i];
  MishLayer<7>{}.forward<double>(nullptr, in, out);
  for (int i = 0; i < 7; ++i) {
    INFO("x = " << x[i]);
    CHECK_THAT(out(i, 0), WithinRel(expected[i], 1e-14) || WithinAbs(expected[i], 1e-300));
  }

  SECTION("float agrees and stays finite far out") {
    Batch<float, 3> f(3, 1), fo(3, 1);
    f << -200.f, 1.f, 200.f;
    MishLayer<3>{}.forward<float>(nullptr, f, fo);
    CHECK(fo.allFinite());
    CHECK_THAT(fo(1, 0), WithinRel(0.8650983882673103f, 1e-6f));
    CHECK(fo(2, 0) == 200.f);
    CHECK(std::abs(fo(0, 0)) < 1e-30f);
  }
}

TEST_CASE("LayerNorm normalises each sample with the biased variance", "[nn][layernorm]") {
  LayerNorm<4> ln;
  Arena<double> params(LayerNorm<4>::param_count);
  Rng rng(0);
  ln.init(params.data(), rng, false, InitOptions{});
  CHECK(params.head(4).isOnes());
  CHECK(params.tail(4).isZero());
  // x = (1, 2, 3, 4): mean 2.5, biased variance 1.25, y = (x - 2.5) / sqrt(1.25 + 1e-5).
  Batch<double, 4> x(4, 2), y(4, 2);
  x.col(0) << 1, 2, 3, 4;
  x.col(1).setConstant(7.0);  // constant: the output is the bias
  ln.forward<double>(params.data(), x, y);
  CHECK_THAT(y(0, 0), WithinRel(-1.3416354199689269, 1e-14));
  CHECK_THAT(y(1, 0), WithinRel(-0.447211806656309, 1e-14));
  CHECK_THAT(y(2, 0), WithinRel(0.447211806656309, 1e-14));
  CHECK_THAT(y(3, 0), WithinRel(1.3416354199689269, 1e-14));
  CHECK(y.col(1).isZero());

  SECTION("gain and bias") {
    LayerNorm<3> ln3;
    Arena<double> p(6);
    p << 2.0, 1.0, 0.5, 0.1, 0.0, -0.1;
    Batch<double, 3> a(3, 1), b(3, 1);
    a << 0.5, -1.0, 2.0;  // mean 0.5, variance 1.5
    ln3.forward<double>(p.data(), a, b);
    CHECK_THAT(b(0, 0), WithinAbs(0.1, 1e-15));
    CHECK_THAT(b(1, 0), WithinRel(-1.2247407889290967, 1e-14));
    CHECK_THAT(b(2, 0), WithinRel(0.5123703944645484, 1e-14));
  }
}

TEST_CASE("SimNorm makes each group a probability vector", "[nn][simnorm]") {
  Rng rng(3);
  Batch<double, 24> x(24, 5), y(24, 5);
  test::fill_normal(x, rng, 4.0);
  x(3, 2) += 700.0;  // a huge entry must not overflow: the softmax subtracts the max
  SimNormLayer<24, 8>{}.forward<double>(nullptr, x, y);
  CHECK(y.allFinite());
  CHECK((y.array() >= 0.0).all());
  for (Index j = 0; j < 5; ++j) {
    for (Index g = 0; g < 3; ++g) {
      CHECK_THAT(y.col(j).segment<8>(g * 8).sum(), WithinAbs(1.0, 1e-14));
    }
  }
  CHECK_THAT(y(3, 2), WithinAbs(1.0, 1e-14));
  // Softmax of (0, log 3) is (1/4, 3/4).
  Batch<double, 2> two(2, 1), two_out(2, 1);
  two << 0.0, std::log(3.0);
  SimNormLayer<2, 2>{}.forward<double>(nullptr, two, two_out);
  CHECK_THAT(two_out(0, 0), WithinRel(0.25, 1e-14));
  CHECK_THAT(two_out(1, 0), WithinRel(0.75, 1e-14));
}

// In float, groups of 8 run in AVX registers where the build has AVX2 (a 512-bit register
// holds two): with AVX-512, widths 8 and 24 end in a 256-bit rest, 16 and 32 do not.
template <int Width>
void check_float_simnorm_against_double() {
  INFO("width " << Width);
  Rng rng(Width);
  Batch<double, Width> x(Width, 7), dy(Width, 7);
  test::fill_normal(x, rng, 4.0);
  test::fill_normal(dy, rng, 1.0);
  x(Width - 1, 3) += 90.0;  // e^90 overflows float: the max must be subtracted per group
  x(0, 5) -= 90.0;
  const Batch<float, Width> xf = x.template cast<float>(), dyf = dy.template cast<float>();
  const SimNormLayer<Width, 8> layer;

  Batch<double, Width> y(Width, 7);
  layer.template forward<double>(nullptr, x, y);
  Batch<float, Width> yf(Width, 7);
  layer.template forward<float>(nullptr, xf, yf);
  REQUIRE(yf.allFinite());
  CHECK((yf.template cast<double>() - y).cwiseAbs().maxCoeff() < 1e-6);

  // The column path (a NormedLinear's activation) equals the batch path.
  Batch<float, Width> columns = xf;
  for (Index j = 0; j < columns.cols(); ++j) {
    Eigen::Map<Eigen::Array<float, Width, 1>> column(columns.col(j).data());
    SimNorm<8>::forward_column(column);
  }
  CHECK((columns - yf).cwiseAbs().maxCoeff() == 0.0f);

  typename SimNormLayer<Width, 8>::template Tape<double> tape;
  typename SimNormLayer<Width, 8>::template Tape<float> tapef;
  Batch<double, Width> dx(Width, 7);
  Batch<float, Width> dxf(Width, 7);
  BatchRef<double, Width> dx_ref(dx);
  BatchRef<float, Width> dxf_ref(dxf);
  layer.template backward<double>(nullptr, x, y, tape, dy, nullptr, &dx_ref);
  layer.template backward<float>(nullptr, xf, yf, tapef, dyf, nullptr, &dxf_ref);
  CHECK((dxf.template cast<double>() - dx).cwiseAbs().maxCoeff() < 1e-5);
}

TEST_CASE("SimNorm in float agrees with double, forward and backward, at every register split",
          "[nn][simnorm]") {
  check_float_simnorm_against_double<8>();
  check_float_simnorm_against_double<16>();
  check_float_simnorm_against_double<24>();
  check_float_simnorm_against_double<32>();
}

TEST_CASE("Linear computes W x + b with W stored out x in", "[nn][linear]") {
  Arena<double> p(Linear<2, 3>::param_count);
  p << 1, 2, 3, 4, 5, 6,  // W column-major: W = [1 4; 2 5; 3 6]
      0.5, -0.5, 1.0;     // b
  Batch<double, 2> x(2, 1);
  x << 1, -1;
  Batch<double, 3> y(3, 1);
  Linear<2, 3>{}.forward<double>(p.data(), x, y);
  CHECK(y(0, 0) == 1 - 4 + 0.5);
  CHECK(y(1, 0) == 2 - 5 - 0.5);
  CHECK(y(2, 0) == 3 - 6 + 1.0);
}

TEST_CASE("NormedLinear dropout is inverted, seeded and training-only", "[nn][dropout]") {
  NormedLinear<16, 64, Identity> layer(0.25);
  Rng init_rng(5);
  Arena<double> p(decltype(layer)::param_count);
  layer.init(p.data(), init_rng, false, InitOptions{});
  Batch<double, 16> x(16, 50);
  test::fill_normal(x, init_rng);
  Batch<double, 64> eval_a(64, 50), eval_b(64, 50), train_a(64, 50), train_b(64, 50);
  layer.forward<double>(p.data(), x, eval_a);
  layer.forward<double>(p.data(), x, eval_b);
  CHECK(eval_a == eval_b);

  decltype(layer)::Tape<double> tape_a, tape_b;
  Rng rng_a(9), rng_b(9);
  layer.forward_train<double>(p.data(), x, train_a, tape_a, rng_a);
  layer.forward_train<double>(p.data(), x, train_b, tape_b, rng_b);
  CHECK(train_a == train_b);  // same seed, same mask
  CHECK(train_a != eval_a);
  const Index dropped = (tape_a.mask.array() == 0.0).count();
  const double fraction = static_cast<double>(dropped) / static_cast<double>(tape_a.mask.size());
  CHECK_THAT(fraction, WithinAbs(0.25, 0.03));
  CHECK(((tape_a.mask.array() == 0.0) || (tape_a.mask.array() == 1.0 / 0.75)).all());
  CHECK_THROWS_AS(layer.set_dropout(1.0), ConfigError);
}

TEST_CASE("NormedLinear adds the Linear's bias in its LayerNorm pass: the same as the layers one after another",
          "[nn][linear]") {
  constexpr int In = 20, Out = 48;
  using Layer = NormedLinear<In, Out>;
  const Index n = 70;  // a whole panel of the accelerated product, columns left over, and a part block of LayerNorm
  Rng rng(21);
  Arena<double> p(Layer::param_count);
  test::fill_normal(p, rng);  // biases and gains away from their initial 0 and 1
  Batch<double, In> x(In, n);
  test::fill_normal(x, rng);
  Batch<double, Out> pre(Out, n);
  Linear<In, Out>{}.forward<double>(p.data(), x, pre);
  // LayerNorm, then Mish, of the Linear's output (with dropout's mask applied first).
  const auto reference = [&](const Batch<double, Out>& linear) {
    Batch<double, Out> normed(Out, n);
    LayerNorm<Out>{}.forward<double>(p.data() + Layer::ln_offset, linear, normed);
    return Batch<double, Out>(normed.unaryExpr([](double v) { return v * std::tanh(std::log1p(std::exp(v))); }));
  };
  const Batch<double, Out> expected = reference(pre);
  Batch<double, Out> y(Out, n);
  Layer layer;
  SECTION("inference, by Eigen and on a Gemm") {
    layer.forward<double>(p.data(), x, y);
    CHECK((y - expected).cwiseAbs().maxCoeff() <= 1e-12);
    Gemm<double> gemm(Out, n, In);
    gemm.prepare(Out, In);
    y.setConstant(std::numeric_limits<double>::quiet_NaN());
    layer.forward<double>(p.data(), x, y, &gemm);
    CHECK((y - expected).cwiseAbs().maxCoeff() <= 1e-12);
  }
  SECTION("training, without and with dropout") {
    TrainingProducts<double> products;
    Layer::Tape<double> tape;
    layer.forward_train<double>(p.data(), x, y, tape, rng, &products);
    CHECK((y - expected).cwiseAbs().maxCoeff() <= 1e-12);
    layer.set_dropout(0.2);
    layer.forward_train<double>(p.data(), x, y, tape, rng, &products);
    const Batch<double, Out> masked = pre.cwiseProduct(tape.mask);
    CHECK((y - reference(masked)).cwiseAbs().maxCoeff() <= 1e-12);
  }
}
