// Mlp composition: layout of the arena, the two forwards, and large networks.

#include <catch2/catch.hpp>
#include <pthread.h>

#include "bmpc/nn.hpp"
#include "support/finite_difference.hpp"

using namespace bmpc;
using namespace bmpc::nn;

TEST_CASE("Mlp lays its layers out in one arena", "[nn][mlp]") {
  using Net = Mlp<float, NormedLinear<18, 12>, NormedLinear<12, 12>, Linear<12, 101>>;
  STATIC_REQUIRE(Net::in_dim == 18);
  STATIC_REQUIRE(Net::out_dim == 101);
  STATIC_REQUIRE(Net::num_layers == 3);
  STATIC_REQUIRE(Net::param_count == (18 * 12 + 3 * 12) + (12 * 12 + 3 * 12) + (12 * 101 + 101));
  STATIC_REQUIRE(Net::max_hidden_width == 12);
  const auto tensors = Net::tensors();
  REQUIRE(tensors.size() == 10);
  CHECK(tensors[0].name == "layer0.linear.weight");
  CHECK(tensors[0].rows == 12);
  CHECK(tensors[0].cols == 18);
  CHECK(tensors[3].name == "layer0.ln.bias");
  CHECK(tensors[8].name == "layer2.linear.weight");
  CHECK(tensors[9].name == "layer2.linear.bias");
  Index next = 0;
  for (const auto& t : tensors) {
    CHECK(t.offset == next);  // contiguous, no gaps
    next += t.size();
  }
  CHECK(next == Net::param_count);
}

TEST_CASE("inference and training forwards agree without dropout", "[nn][mlp]") {
  using Net = Mlp<double, NormedLinear<9, 32>, NormedLinear<32, 20>, NormedLinear<20, 16, SimNorm<8>>>;
  Net net;
  Rng rng(8);
  Arena<double> p = Net::make_arena();
  net.init(p.data(), rng);
  Batch<double, 9> x(9, 13);
  test::fill_normal(x, rng);

  auto ws = net.make_workspace(13);
  Batch<double, 16> y(16, 13);
  net.forward(p.data(), x, y, ws);
  CHECK(y == net.forward(p.data(), x));

  Net::Tape tape;
  CHECK(net.forward_train(p.data(), x, tape, rng) == y);
  CHECK(tape.input() == x);

  SECTION("a workspace serves any smaller batch") {
    // The same up to rounding: the product kernels treat column counts differently.
    Batch<double, 16> y3(16, 3);
    net.forward(p.data(), x.leftCols(3), y3, ws);
    CHECK((y3 - y.leftCols(3)).cwiseAbs().maxCoeff() <= 1e-14);
  }
}

TEST_CASE("a training forward and backward compute on the tape's Gemm what Eigen's products give", "[nn][mlp]") {
  // Widths past one panel of columns, so the accelerated kernels run where the build has
  // them (for W x, Wᵀ d and d xᵀ), and a column count with a leftover for Eigen.
  using L0 = NormedLinear<70, 96>;
  using L1 = NormedLinear<96, 80>;
  using L2 = Linear<80, 65>;
  using Net = Mlp<double, L0, L1, L2>;
  Net net;
  Rng rng(3);
  Arena<double> p = Net::make_arena();
  net.init(p.data(), rng);
  const Index n = 150;
  Batch<double, 70> x(70, n);
  Batch<double, 65> dy(65, n);
  test::fill_normal(x, rng);
  test::fill_normal(dy, rng);

  Net::Tape tape;
  const Batch<double, 65> y = net.forward_train(p.data(), x, tape, rng);
  Arena<double> g = Net::make_arena();
  Batch<double, 70> dx(70, n);
  net.backward(p.data(), tape, dy, g.data(), dx);
  const bool accelerated = Gemm<double>::accelerated();
  CHECK((tape.products.gemm.tiles(96, 70) > 0) == accelerated);  // W x
  CHECK((tape.products.gemm.tiles_transposed(65, n, 80) > 0) == accelerated);  // dW += d xᵀ
  CHECK((tape.products.gemm.tiles(80, 65) > 0) == accelerated);  // dx = Wᵀ d

  // The same layer by layer, every product by Eigen.
  L0::Tape<double> t0;
  L1::Tape<double> t1;
  L2::Tape<double> t2;
  Batch<double, 96> h0(96, n), d0(96, n);
  Batch<double, 80> h1(80, n), d1(80, n);
  Batch<double, 65> out(65, n);
  net.layer<0>().forward_train<double>(p.data() + Net::offsets[0], x, h0, t0, rng);
  net.layer<1>().forward_train<double>(p.data() + Net::offsets[1], h0, h1, t1, rng);
  net.layer<2>().forward_train<double>(p.data() + Net::offsets[2], h1, out, t2, rng);
  Arena<double> g_ref = Net::make_arena();
  Batch<double, 70> dx_ref(70, n);
  BatchRef<double, 80> d1_ref(d1);
  BatchRef<double, 96> d0_ref(d0);
  BatchRef<double, 70> dx_ref_ref(dx_ref);
  net.layer<2>().backward<double>(p.data() + Net::offsets[2], h1, out, t2, dy, g_ref.data() + Net::offsets[2], &d1_ref);
  net.layer<1>().backward<double>(p.data() + Net::offsets[1], h0, h1, t1, d1, g_ref.data() + Net::offsets[1], &d0_ref);
  net.layer<0>().backward<double>(p.data() + Net::offsets[0], x, h0, t0, d0, g_ref.data() + Net::offsets[0], &dx_ref_ref);

  auto close = [](const auto& a, const auto& b) { return (a - b).cwiseAbs().maxCoeff() <= 1e-12 * (1.0 + b.cwiseAbs().maxCoeff()); };
  CHECK(close(y, out));
  CHECK(close(g, g_ref));
  CHECK(close(dx, dx_ref));
}

namespace {
// TD-MPC2's 5M dynamics net at 6 actions: 518 → 512 → 512 → 512 (SimNorm).
using Dynamics5M = Mlp<float, NormedLinear<518, 512>, NormedLinear<512, 512>,
                       NormedLinear<512, 512, SimNorm<8>>>;

void* build_and_run_5m(void* ok) {
  Dynamics5M net;
  Rng rng(1);
  Arena<float> p = Dynamics5M::make_arena();
  net.init(p.data(), rng);
  Batch<float, 518> x = Batch<float, 518>::Ones(518, 4);
  Batch<float, 512> y = net.forward(p.data(), x);
  Dynamics5M::Tape tape;
  net.forward_train(p.data(), x, tape, rng);
  Arena<float> g = Dynamics5M::make_arena();
  net.backward(p.data(), tape, y, g.data());
  *static_cast<bool*>(ok) = y.allFinite() && g.allFinite() &&
                            std::abs(y.col(0).head<8>().sum() - 1.0f) < 1e-5f;
  return nullptr;
}
}  // namespace

TEST_CASE("a 5M-size network lives on the heap and runs on a 256 KiB stack", "[nn][mlp]") {
  // 4 × 512 × 512 weights would be 1 MiB per matrix: the stack must never hold them.
  pthread_attr_t attr;
  pthread_attr_init(&attr);
  pthread_attr_setstacksize(&attr, 256 * 1024);
  pthread_t thread;
  bool ok = false;
  REQUIRE(pthread_create(&thread, &attr, build_and_run_5m, &ok) == 0);
  pthread_join(thread, nullptr);
  pthread_attr_destroy(&attr);
  CHECK(ok);
  CHECK(Dynamics5M::param_count == 518 * 512 + 3 * 512 + 2 * (512 * 512 + 3 * 512));
}
