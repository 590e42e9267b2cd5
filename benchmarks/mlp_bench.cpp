// The dynamics net of docs/algorithm.md §1.2 at TD-MPC2's 1M and 5M sizes (6 actions): inference forward
// and training forward + backward, next to plain Eigen matrix products of the same
// shapes (a reference), after the machine's fp32 and bf16 peak rows (peak.hpp), which
// docs/performance.md takes every share of. GFLOP/s counts the matrix products only: 2·in·out per sample
// and layer forward, three times that for forward + backward.
//
//   bmpc_bench_mlp --benchmark_counters_tabular=true

#include <benchmark/benchmark.h>

#include <bmpc/bmpc.hpp>
#include <vector>

#include "flops.hpp"
#include "peak.hpp"

namespace {

using namespace bmpc::nn;

template <int Latent, int Hidden, int Action>
using Dynamics = Mlp<float, NormedLinear<Latent + Action, Hidden>, NormedLinear<Hidden, Hidden>,
                     NormedLinear<Hidden, Latent, SimNorm<8>>>;
using Dynamics1M = Dynamics<128, 384, 6>;
using Dynamics5M = Dynamics<512, 512, 6>;

void set_rate(benchmark::State& state, double flops_per_iteration) {
  state.counters["GFLOP/s"] = benchmark::Counter(flops_per_iteration / 1e9,
                                                 benchmark::Counter::kIsIterationInvariantRate);
}

template <typename Net>
void BM_forward(benchmark::State& state) {
  const Index batch = state.range(0);
  Net net;
  bmpc::Rng rng(1);
  Arena<float> p = Net::make_arena();
  net.init(p.data(), rng);
  Batch<float, Net::in_dim> x = Batch<float, Net::in_dim>::Random(Net::in_dim, batch);
  Batch<float, Net::out_dim> y(Net::out_dim, batch);
  auto ws = net.make_workspace(batch);
  for (auto _ : state) {
    net.forward(p.data(), x, y, ws);
    benchmark::DoNotOptimize(y.data());
  }
  set_rate(state, bench::flops<Net>(batch));
}

template <typename Net>
void BM_train(benchmark::State& state) {
  const Index batch = state.range(0);
  Net net;
  bmpc::Rng rng(1);
  Arena<float> p = Net::make_arena(), g = Net::make_arena();
  net.init(p.data(), rng);
  Batch<float, Net::in_dim> x = Batch<float, Net::in_dim>::Random(Net::in_dim, batch);
  Batch<float, Net::in_dim> dx(Net::in_dim, batch);
  Batch<float, Net::out_dim> dy = Batch<float, Net::out_dim>::Random(Net::out_dim, batch);
  typename Net::Tape tape;
  for (auto _ : state) {
    net.forward_train(p.data(), x, tape, rng);
    net.backward(p.data(), tape, dy, g.data(), dx);
    benchmark::DoNotOptimize(g.data());
  }
  set_rate(state, 3.0 * bench::flops<Net>(batch));
}

// The reference: the same chain of products with nothing else (no bias, norm, activation).
template <typename Net, bool Backward>
void BM_gemm(benchmark::State& state) {
  const Index batch = state.range(0);
  constexpr std::size_t n = Net::num_layers;
  std::vector<Eigen::MatrixXf> w, acts, grads_w;
  for (std::size_t i = 0; i < n; ++i) {
    w.push_back(Eigen::MatrixXf::Random(Net::widths[i + 1], Net::widths[i]));
    grads_w.push_back(Eigen::MatrixXf::Zero(Net::widths[i + 1], Net::widths[i]));
  }
  for (std::size_t i = 0; i <= n; ++i) acts.push_back(Eigen::MatrixXf::Random(Net::widths[i], batch));
  std::vector<Eigen::MatrixXf> d = acts;
  for (auto _ : state) {
    for (std::size_t i = 0; i < n; ++i) acts[i + 1].noalias() = w[i] * acts[i];
    if constexpr (Backward) {
      for (std::size_t i = n; i-- > 0;) {
        grads_w[i].noalias() += d[i + 1] * acts[i].transpose();
        d[i].noalias() = w[i].transpose() * d[i + 1];
      }
    }
    benchmark::DoNotOptimize(acts.back().data());
    benchmark::DoNotOptimize(d.front().data());
  }
  set_rate(state, (Backward ? 3.0 : 1.0) * bench::flops<Net>(batch));
}

#define BMPC_MLP_BENCH(Net)                                                              \
  BENCHMARK_TEMPLATE(BM_forward, Net)->Arg(1)->Arg(256)->Arg(512);                       \
  BENCHMARK_TEMPLATE(BM_gemm, Net, false)->Arg(1)->Arg(256)->Arg(512);                   \
  BENCHMARK_TEMPLATE(BM_train, Net)->Arg(1)->Arg(256)->Arg(512);                         \
  BENCHMARK_TEMPLATE(BM_gemm, Net, true)->Arg(1)->Arg(256)->Arg(512);

BENCHMARK(bench::BM_fp32_peak)->Arg(1)->Iterations(1);
BENCHMARK(bench::BM_bf16_peak)->Arg(1)->Iterations(1);
BMPC_MLP_BENCH(Dynamics1M)
BMPC_MLP_BENCH(Dynamics5M)

}  // namespace
