// The layers' product kernel at the planner's shapes: nn::Gemm (the kernel this build
// chose, BMPC_KERNELS) against Eigen's own product, y += W x with W the layer's m × k
// weights and 256 columns (one planner chunk). Run the two interleaved in one process,
// so that they see the same machine:
//
//   bmpc_bench_kernel --benchmark_counters_tabular=true --benchmark_repetitions=5 \
//     --benchmark_enable_random_interleaving=true --benchmark_report_aggregates_only=true
//
// Shapes (m × k): the `cpu` preset's 64 × 37 and 64 × 64, the small preset's 256 × 70,
// 256 × 256 and 64 × 256, the 1M preset's 384 × 134, 384 × 384 and 128 × 384, and the 5M
// preset's 512 × 518 and 512 × 512 (encoder and dynamics layers of docs/algorithm.md §1.2
// at obs 24 / action 6).

#include <benchmark/benchmark.h>

#include <bmpc/nn/gemm.hpp>

#include "peak.hpp"

namespace {

using bmpc::nn::Gemm;
using bmpc::nn::Index;

void shapes(benchmark::internal::Benchmark* b) {
  for (const auto& [m, k] : {std::pair<Index, Index>{64, 37}, {64, 64}, {256, 70}, {256, 256}, {64, 256}, {384, 134},
                             {384, 384}, {128, 384}, {512, 518}, {512, 512}}) {
    b->Args({m, k, 256});
  }
}

struct Operands {
  Eigen::MatrixXf w, x, y;
  explicit Operands(const benchmark::State& state)
      : w(Eigen::MatrixXf::Random(state.range(0), state.range(1))),
        x(Eigen::MatrixXf::Random(state.range(1), state.range(2))),
        y(Eigen::MatrixXf::Zero(state.range(0), state.range(2))) {}
};

void rate(benchmark::State& state) {
  const double flops = 2.0 * static_cast<double>(state.range(0) * state.range(1) * state.range(2));
  state.counters["GFLOP/s"] = benchmark::Counter(flops / 1e9, benchmark::Counter::kIsIterationInvariantRate);
  state.counters["peak"] = bench::fp32_peak_gflops(1);
}

void BM_eigen_product(benchmark::State& state) {
  Operands o(state);
  for (auto _ : state) {
    o.y.noalias() += o.w * o.x;
    benchmark::DoNotOptimize(o.y.data());
  }
  rate(state);
}

void BM_layer_product(benchmark::State& state) {
  Operands o(state);
  Gemm<float> gemm(o.w.rows(), o.x.cols(), o.w.cols());
  gemm.prepare(o.w.rows(), o.w.cols());
  for (auto _ : state) {
    gemm.multiply_add(o.w, o.x, o.y);
    benchmark::DoNotOptimize(o.y.data());
  }
  rate(state);
  state.SetLabel(Gemm<float>::accelerated() ? "libxsmm build" : "eigen build");
}

BENCHMARK(bench::BM_fp32_peak)->Arg(1)->Iterations(1);
BENCHMARK(BM_eigen_product)->Apply(shapes);
BENCHMARK(BM_layer_product)->Apply(shapes);

}  // namespace
