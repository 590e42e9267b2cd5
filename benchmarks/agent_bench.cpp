// The hot paths of BMPC at docs/algorithm.md's defaults: one acting plan (1M, small and 5M
// presets, obs 24 / action 6), one reanalysis plan of 60 observations, one full update at batch
// 256 (also at the cpu preset), each on 1 and 2 threads, and one network-policy forward
// for a single observation (in the model and in the deployed bmpc::Policy, and from the
// full training agent with its heap size), the bf16 weights' conversion after an update,
// and the two-hot decoding of a plan's values. GFLOP/s counts the matrix products of the
// networks (2 · in · out per sample and layer forward, 3× for forward + backward). Each
// row also reports, for its thread count, the machine's fp32 peak (`peak`, peak.hpp: the figure every share in
// docs/performance.md is taken of) and plain Eigen products of the planner's shapes
// (`gemm`, a reference), both measured in the same run.
//
//   bmpc_bench_agent --benchmark_counters_tabular=true

#include <benchmark/benchmark.h>

#include <bmpc/bmpc.hpp>
#include <bmpc/planning/mppi.hpp>

#include "flops.hpp"
#include "peak.hpp"
#include <chrono>
#include <malloc.h>
#include <map>

namespace {

using namespace bmpc;
using nn::Index;
using bench::flops;
using bench::plan_flops;
using bench::update_flops;

// Plain float GEMM (384 × 384) · (384 × 512 per thread), one slice per thread.
double gemm_gflops(int threads) {
  static std::map<int, double> cache;
  if (auto it = cache.find(threads); it != cache.end()) return it->second;
  const Index n = 512;
  std::vector<Eigen::MatrixXf> w(threads, Eigen::MatrixXf::Random(384, 384));
  std::vector<Eigen::MatrixXf> x(threads, Eigen::MatrixXf::Random(384, n));
  std::vector<Eigen::MatrixXf> y(threads, Eigen::MatrixXf::Zero(384, n));
  ThreadPool pool(threads);
  auto work = [&](int k) { y[k].noalias() = w[k] * x[k]; };
  for (int i = 0; i < 20; ++i) pool.run(work);
  int reps = 0;
  const auto start = std::chrono::steady_clock::now();
  double seconds = 0;
  while (seconds < 1.0) {
    pool.run(work);
    ++reps;
    seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  }
  const double g = 2.0 * 384 * 384 * n * threads * reps / seconds / 1e9;
  cache[threads] = g;
  return g;
}

void report(benchmark::State& state, double flops_per_iteration, int threads) {
  state.counters["GFLOP/s"] =
      benchmark::Counter(flops_per_iteration / 1e9, benchmark::Counter::kIsIterationInvariantRate);
  state.counters["peak"] = bench::fp32_peak_gflops(threads);
  state.counters["gemm"] = gemm_gflops(threads);
  state.counters["threads"] = threads;
}

// A model with the initialisation of docs/algorithm.md §1.4, computing in `precision`.
template <Dims D>
Model<D> initialised_model(nn::Precision precision = nn::Precision::fp32) {
  ModelConfig config;
  config.discount = 0.99;
  Model<D> model(config);
  Rng rng(1);
  model.initialize(rng);
  model.set_precision(precision);
  return model;
}

// The plans' second argument: 0 fp32, 1 bf16 (the label names the bf16 kernel).
nn::Precision precision_arg(benchmark::State& state) {
  if (state.range(1) == 0) return nn::Precision::fp32;
  state.SetLabel(nn::choose_bf16_kernel() == nn::Bf16Kernel::hardware ? "bf16, avx512bf16" : "bf16, emulated");
  return nn::Precision::bf16;
}

// How the bf16 plan's action and value compare with the fp32 plan's on the same
// weights, observations and random draws: 64 observations, first-step plans without
// noise; `agree`: the share of actions within 0.05 of fp32's in every dimension;
// `action_err`: the mean largest difference; `value_err`: the mean |Δ value| / |value|.
// The weights are perturbed from the initialisation so that plans differ by observation.
template <Dims D>
void BM_bf16_plan_agreement(benchmark::State& state) {
  Model<D> fp32 = initialised_model<D>();
  Rng noise(5);
  for (Index i = 0; i < fp32.model_params().size(); ++i) fp32.model_params()[i] += 0.02f * static_cast<float>(noise.normal());
  Model<D> bf16 = fp32;
  bf16.set_precision(nn::Precision::bf16);
  MppiConfig config;
  ThreadPool pool(1);
  constexpr int n = 64;
  double agree = 0, action_err = 0, value_err = 0;
  for (auto _ : state) {
    Mppi<Model<D>> p32(fp32, config, pool, 1, 7), p16(bf16, config, pool, 1, 7);
    for (int i = 0; i < n; ++i) {
      const nn::Batch<float, D.obs> obs = nn::Batch<float, D.obs>::Random(D.obs, 1);
      const auto a = p32.plan(fp32, obs, {.first_step = true, .noise = Noise::none});
      const auto b = p16.plan(bf16, obs, {.first_step = true, .noise = Noise::none});
      const double diff = (a.action - b.action).cwiseAbs().maxCoeff();
      agree += diff <= 0.05 ? 1 : 0;
      action_err += diff;
      value_err += std::abs(a.value - b.value) / std::max(1e-6, std::abs(static_cast<double>(a.value)));
    }
  }
  state.counters["agree"] = agree / n;
  state.counters["action_err"] = action_err / n;
  state.counters["value_err"] = value_err / n;
  state.SetLabel(nn::choose_bf16_kernel() == nn::Bf16Kernel::hardware ? "avx512bf16" : "emulated");
}

template <Dims D>
void BM_plan_acting(benchmark::State& state) {
  using Model = bmpc::Model<D>;
  const int threads = static_cast<int>(state.range(0));
  const Model model = initialised_model<D>(precision_arg(state));
  MppiConfig config;
  ThreadPool pool(threads);
  Mppi<Model> planner(model, config, pool, 1, 2);
  nn::Batch<float, D.obs> obs = nn::Batch<float, D.obs>::Random(D.obs, 1);
  bool first = true;
  for (auto _ : state) {
    benchmark::DoNotOptimize(planner.plan(model, obs, {.first_step = first}).action.data());
    first = false;
  }
  report(state, plan_flops<Model>(config, 1), threads);
}

template <Dims D>
void BM_plan_reanalysis(benchmark::State& state) {
  using Model = bmpc::Model<D>;
  const int threads = static_cast<int>(state.range(0));
  constexpr Index n = 60;
  const Model model = initialised_model<D>(precision_arg(state));
  MppiConfig config;
  ThreadPool pool(threads);
  Mppi<Model> planner(model, config, pool, n, 2);
  nn::Batch<float, D.obs> obs = nn::Batch<float, D.obs>::Random(D.obs, n);
  nn::Batch<float, D.action> mean(D.action, n), std(D.action, n);
  nn::Batch<float, 1> value(1, n);
  for (auto _ : state) {
    planner.plan_batch(model, obs, mean, std, value);
    benchmark::DoNotOptimize(mean.data());
  }
  report(state, plan_flops<Model>(config, n), threads);
}

template <Dims D>
void BM_update(benchmark::State& state) {
  using M = Learner<D>;
  const int threads = static_cast<int>(state.range(0));
  ThreadPool pool(threads);
  ModelConfig config;
  config.discount = 0.99;
  M model(config, LearnerConfig{}, 1);
  model.set_thread_pool(pool);
  const int h = 3;
  const Index b = 256;
  TrainingBatch<D, float> batch;
  batch.resize(h, b);
  batch.obs.setRandom();
  batch.action.setRandom();
  batch.reward.setRandom();
  batch.expert_mean.setRandom();
  batch.expert_std.setConstant(0.5f);
  for (auto _ : state) {
    benchmark::DoNotOptimize(model.update(batch).model.total);
  }
  report(state, update_flops<M>(h, b), threads);
}

template <Dims D>
void BM_policy_forward(benchmark::State& state) {
  using Model = bmpc::Model<D>;
  const Model model = initialised_model<D>();
  auto ws = model.make_workspace(1);
  nn::Batch<float, D.obs> obs = nn::Batch<float, D.obs>::Random(D.obs, 1);
  nn::Batch<float, D.latent> z(D.latent, 1);
  nn::Batch<float, D.action> action(D.action, 1);
  for (auto _ : state) {
    model.encode(obs, z, ws);
    model.policy_mean(z, action, ws);
    benchmark::DoNotOptimize(action.data());
  }
  report(state, flops<typename Model::Encoder>(1) + flops<typename Model::Policy>(1), 1);
}

// The deployed network policy (bmpc::Policy): the same forward without the agent; with
// argument 1, its products in bf16 (on AVX512-BF16 where the CPU has it, the label says).
template <Dims D>
void BM_deployed_policy(benchmark::State& state) {
  const auto precision = state.range(0) == 1 ? nn::Precision::bf16 : nn::Precision::fp32;
  Policy<D> policy(initialised_model<D>(), precision);
  const typename Policy<D>::Obs obs = Policy<D>::Obs::Random();
  for (auto _ : state) benchmark::DoNotOptimize(policy.act(obs).data());
  report(state, flops<typename Policy<D>::Encoder>(1) + flops<typename Policy<D>::PolicyNet>(1), 1);
  state.counters["resident_KiB"] = static_cast<double>(policy.resident_bytes()) / 1024.0;
  if (precision == nn::Precision::bf16) {
    state.SetLabel(nn::choose_bf16_kernel() == nn::Bf16Kernel::hardware ? "bf16, avx512bf16" : "bf16, emulated");
  }
}

// The same network-policy action from the full training agent (model, learner with its
// gradients and Adam states, planner, a 100k-step replay buffer), with the heap it holds.
template <Dims D>
void BM_training_agent_policy(benchmark::State& state) {
  const auto heap = [] {
    const struct mallinfo2 m = mallinfo2();
    return static_cast<double>(m.uordblks + m.hblkhd);
  };
  const double before = heap();
  Agent<D> agent(AgentConfig{}, 100'000);
  const double held = heap() - before;
  const Observation<D.obs> obs = Observation<D.obs>::Random();
  const ActOptions options{.policy = ActingPolicy::network, .noise = Noise::none};
  for (auto _ : state) benchmark::DoNotOptimize(agent.act(obs, options).action.data());
  state.counters["resident_KiB"] = held / 1024.0;
}

// Model::refresh_bf16, which a bf16 agent runs after every update: every weight converted
// again (4 bytes read and 2 written per parameter; `GB/s` counts both).
template <Dims D>
void BM_refresh_bf16(benchmark::State& state) {
  Model<D> model = initialised_model<D>(nn::Precision::bf16);
  for (auto _ : state) {
    model.refresh_bf16();
    benchmark::ClobberMemory();
  }
  using M = Model<D>;
  const double params = static_cast<double>(M::model_param_count + M::num_policies * M::policy_param_count);
  state.counters["params"] = params;
  state.counters["GB/s"] = benchmark::Counter(6.0 * params / 1e9, benchmark::Counter::kIsIterationInvariantRate);
}

// The two-hot decoding of a plan's rewards or values: 101 logits for each of 512 samples,
// argument 0 column by column (TwoHot::decode), 1 as a batch (TwoHot::decode_batch, 16
// columns at a time); `ns/column` per decoded value.
void BM_two_hot_decode(benchmark::State& state) {
  const TwoHot<101> two_hot;
  const Index n = 512;
  const Eigen::Matrix<float, 101, Eigen::Dynamic> logits = 3.0f * Eigen::Matrix<float, 101, Eigen::Dynamic>::Random(101, n);
  Eigen::Matrix<float, 1, Eigen::Dynamic> out(1, n);
  for (auto _ : state) {
    if (state.range(0) == 0) {
      for (Index j = 0; j < n; ++j) out(0, j) = two_hot.decode(logits.col(j));
    } else {
      two_hot.decode_batch(logits, out);
    }
    benchmark::DoNotOptimize(out.data());
  }
  state.counters["ns/column"] = benchmark::Counter(
      static_cast<double>(n) * 1e-9, benchmark::Counter::kIsIterationInvariantRate | benchmark::Counter::kInvert);
}

constexpr Dims k1M = Preset1M<24, 6>;
constexpr Dims kSmall = PresetSmall<24, 6>;
constexpr Dims kCpu = PresetCpu<24, 6>;
constexpr Dims k5M = Preset5M<24, 6>;

BENCHMARK(bench::BM_fp32_peak)->Arg(1)->Arg(2)->Iterations(1);
BENCHMARK(bench::BM_bf16_peak)->Arg(1)->Arg(2)->Iterations(1);
BENCHMARK(bench::BM_read_rate)->Arg(450 << 10)->Arg(900 << 10)->Unit(benchmark::kMicrosecond);
// Plans: threads × precision (0 fp32, 1 bf16).
void plan_args(benchmark::internal::Benchmark* b) {
  for (const int precision : {0, 1}) b->Args({1, precision})->Args({2, precision});
}

BENCHMARK_TEMPLATE(BM_plan_acting, k1M)->Apply(plan_args)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK_TEMPLATE(BM_plan_acting, kSmall)->Apply(plan_args)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK_TEMPLATE(BM_plan_reanalysis, k1M)->Apply(plan_args)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK_TEMPLATE(BM_plan_reanalysis, kSmall)->Apply(plan_args)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK_TEMPLATE(BM_plan_acting, k5M)->Apply(plan_args)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK_TEMPLATE(BM_plan_reanalysis, k5M)->Apply(plan_args)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK_TEMPLATE(BM_bf16_plan_agreement, k1M)->Iterations(1)->Unit(benchmark::kMillisecond);
BENCHMARK_TEMPLATE(BM_bf16_plan_agreement, kSmall)->Iterations(1)->Unit(benchmark::kMillisecond);
BENCHMARK_TEMPLATE(BM_update, k1M)->Arg(1)->Arg(2)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK_TEMPLATE(BM_update, kSmall)->Arg(1)->Arg(2)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK_TEMPLATE(BM_update, kCpu)->Arg(1)->Arg(2)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK_TEMPLATE(BM_policy_forward, k1M)->Unit(benchmark::kMicrosecond);
BENCHMARK_TEMPLATE(BM_policy_forward, kSmall)->Unit(benchmark::kMicrosecond);
BENCHMARK_TEMPLATE(BM_deployed_policy, k1M)->Arg(0)->Arg(1)->Unit(benchmark::kMicrosecond);
BENCHMARK_TEMPLATE(BM_deployed_policy, kSmall)->Arg(0)->Arg(1)->Unit(benchmark::kMicrosecond);
BENCHMARK_TEMPLATE(BM_training_agent_policy, k1M)->Unit(benchmark::kMicrosecond);
BENCHMARK_TEMPLATE(BM_refresh_bf16, k1M)->Unit(benchmark::kMicrosecond);
BENCHMARK_TEMPLATE(BM_refresh_bf16, kSmall)->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_two_hot_decode)->Arg(0)->Arg(1)->Unit(benchmark::kMicrosecond);

}  // namespace
