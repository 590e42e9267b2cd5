// The layers' product kernel at the planner's shapes: nn::Gemm (the kernel this build
// chose, BMPC_KERNELS) against Eigen's own product and, where the build found them,
// Debian's BLIS and OpenBLAS on one thread, y = W x with W the layer's m × k weights and
// 256 columns (one planner chunk); and nn::Gemm's tiles of the wide shapes at several
// sizes. Run them interleaved in one process, so that they see the same machine:
//
//   bmpc_bench_kernel --benchmark_counters_tabular=true --benchmark_repetitions=5 \
//     --benchmark_enable_random_interleaving=true --benchmark_report_aggregates_only=true
//
// Shapes (m × k): the `cpu` preset's 64 × 37 and 64 × 64, the small preset's 256 × 70,
// 256 × 256 and 64 × 256, the 1M preset's 384 × 134, 384 × 384 and 128 × 384, and the 5M
// preset's 512 × 518 and 512 × 512 (encoder and dynamics layers of docs/algorithm.md §1.2
// at obs 24 / action 6). After the products, the pass that follows one in a layer:
// LayerNorm with the bias, then the activation (BM_layer_pass).

#include <benchmark/benchmark.h>

#include <bmpc/nn/activation.hpp>
#include <bmpc/nn/bf16.hpp>
#include <bmpc/nn/gemm.hpp>
#include <bmpc/nn/layer_norm.hpp>

#include "blas_products.hpp"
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
    o.y.noalias() = o.w * o.x;
    benchmark::DoNotOptimize(o.y.data());
  }
  rate(state);
}

void BM_layer_product(benchmark::State& state) {
  Operands o(state);
  Gemm<float> gemm(o.w.rows(), o.x.cols(), o.w.cols());
  gemm.prepare(o.w.rows(), o.w.cols());
  for (auto _ : state) {
    gemm.multiply(o.w, o.x, o.y);
    benchmark::DoNotOptimize(o.y.data());
  }
  rate(state);
  state.SetLabel(Gemm<float>::accelerated() ? "libxsmm build" : "eigen build");
}

// The bf16 product (nn/bf16.hpp) on the same shapes: range(3) 0 the emulated kernel, 1
// the AVX512-BF16 one (skipped on a CPU without it). `bf16 peak`: the vdpbf16ps loop.
void BM_bf16_product(benchmark::State& state) {
  const auto kernel = state.range(3) == 0 ? bmpc::nn::Bf16Kernel::emulated : bmpc::nn::Bf16Kernel::hardware;
  if (kernel == bmpc::nn::Bf16Kernel::hardware && !bmpc::nn::bf16_hardware_available()) {
    state.SkipWithError("this CPU has no AVX512-BF16");
    return;
  }
  Operands o(state);
  const Index m = o.w.rows(), k = o.w.cols(), n = o.x.cols();
  bmpc::nn::Bf16Weights weights;
  weights.assign(o.w.data(), m, k, kernel);
  bmpc::nn::Bf16Product product(m, k, n);
  product.prepare(m, k);
  for (auto _ : state) {
    product.multiply(weights, o.x.data(), n, o.y.data());
    benchmark::DoNotOptimize(o.y.data());
  }
  rate(state);
  state.counters["bf16 peak"] = bench::bf16_peak_gflops(1);
  state.SetLabel(kernel == bmpc::nn::Bf16Kernel::hardware ? "avx512bf16" : "emulated");
}

void bf16_shapes(benchmark::internal::Benchmark* b) {
  for (const Index kernel : {0, 1}) {
    for (const auto& [m, k] : {std::pair<Index, Index>{64, 37}, {64, 64}, {256, 70}, {256, 256}, {64, 256},
                               {384, 134}, {384, 384}, {128, 384}, {512, 518}, {512, 512}}) {
      b->Args({m, k, 256, kernel});
    }
  }
}

// A BLAS library's sgemm on the same operands (skipped where the build did not find it).
void blas_product(benchmark::State& state, const bench::BlasProduct& blas) {
  if (blas.multiply == nullptr) {
    state.SkipWithError("not found when the build was configured");
    return;
  }
  Operands o(state);
  const int m = static_cast<int>(o.w.rows()), k = static_cast<int>(o.w.cols()), n = static_cast<int>(o.x.cols());
  blas.multiply(m, n, k, o.w.data(), o.x.data(), o.y.data());
  if (!o.y.isApprox(o.w * o.x, 1e-4f)) {
    state.SkipWithError("disagrees with Eigen's product");
    return;
  }
  for (auto _ : state) {
    blas.multiply(m, n, k, o.w.data(), o.x.data(), o.y.data());
    benchmark::DoNotOptimize(o.y.data());
  }
  rate(state);
  state.SetLabel(blas.kernel);
}

void BM_blis_product(benchmark::State& state) {
  static const bench::BlasProduct blis = bench::blis_product();
  blas_product(state, blis);
}

void BM_openblas_product(benchmark::State& state) {
  static const bench::BlasProduct openblas = bench::openblas_product();
  blas_product(state, openblas);
}

// The wide shapes with W cut into tiles of at most range(3) KiB (0: one tile, however
// large W is), to choose Gemm::default_tile_bytes().
void BM_layer_product_tiled(benchmark::State& state) {
  Operands o(state);
  Gemm<float> gemm(o.w.rows(), o.x.cols(), o.w.cols());
  const Index kib = state.range(3);
  gemm.prepare(o.w.rows(), o.w.cols(), kib == 0 ? Index{1} << 40 : kib * 1024);
  for (auto _ : state) {
    gemm.multiply(o.w, o.x, o.y);
    benchmark::DoNotOptimize(o.y.data());
  }
  rate(state);
  state.counters["tiles"] = gemm.tiles(o.w.rows(), o.w.cols());
}

void wide_shapes(benchmark::internal::Benchmark* b) {
  for (const auto& [m, k] : {std::pair<Index, Index>{256, 256}, {384, 384}, {512, 518}, {512, 512}}) {
    for (const Index kib : {0, 128, 256, 512}) b->Args({m, k, 256, kib});
  }
}

// NormedLinear's pass after its product over 256 columns: LayerNorm with the Linear's
// bias folded in, then the activation; with `Train`, keeping the tape (and Mish's slope)
// as a training forward does. The pass runs on its own output: LayerNorm keeps it in range.
template <int Width, typename Act, bool Train>
void BM_layer_pass(benchmark::State& state) {
  const Index n = 256;
  Eigen::MatrixXf y = Eigen::MatrixXf::Random(Width, n) * 3.0f, slope(Width, n);
  const Eigen::VectorXf params = Eigen::VectorXf::Random(2 * Width) * 0.1f + Eigen::VectorXf::Ones(2 * Width);
  const Eigen::VectorXf bias = Eigen::VectorXf::Random(Width);
  const bmpc::nn::LayerNorm<Width> norm;
  typename bmpc::nn::LayerNorm<Width>::template Tape<float> tape;
  tape.xhat.resize(Width, n);
  tape.rstd.resize(1, n);
  for (auto _ : state) {
    norm.template normalize<float>(params.data(), bias.data(), y, Train ? &tape : nullptr, [&](auto& column, Index j) {
      if constexpr (Train && Act::needs_input) {
        Act::forward_column_with_slope(column, slope.col(j).array());
      } else {
        Act::forward_column(column);
      }
    });
    benchmark::DoNotOptimize(y.data());
  }
  state.counters["ns/value"] = benchmark::Counter(static_cast<double>(Width * n) * 1e-9,
                                                  benchmark::Counter::kIsIterationInvariantRate |
                                                      benchmark::Counter::kInvert);
}

BENCHMARK(bench::BM_fp32_peak)->Arg(1)->Iterations(1);
BENCHMARK(BM_eigen_product)->Apply(shapes);
BENCHMARK(BM_layer_product)->Apply(shapes);
BENCHMARK(BM_layer_product_tiled)->Apply(wide_shapes);
BENCHMARK(BM_bf16_product)->Apply(bf16_shapes);
BENCHMARK(BM_blis_product)->Apply(shapes);
BENCHMARK(BM_openblas_product)->Apply(shapes);
BENCHMARK(BM_layer_pass<64, bmpc::nn::Mish, false>);
BENCHMARK(BM_layer_pass<64, bmpc::nn::Mish, true>);
BENCHMARK(BM_layer_pass<32, bmpc::nn::SimNorm<8>, false>);
BENCHMARK(BM_layer_pass<128, bmpc::nn::SimNorm<8>, false>);
BENCHMARK(BM_layer_pass<384, bmpc::nn::Mish, false>);
BENCHMARK(BM_layer_pass<384, bmpc::nn::Mish, true>);
BENCHMARK(BM_layer_pass<512, bmpc::nn::Mish, false>);
BENCHMARK(BM_layer_pass<512, bmpc::nn::Mish, true>);

}  // namespace
