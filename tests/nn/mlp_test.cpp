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
