// The hot paths of BMPC at docs/algorithm.md's defaults: one acting plan (1M and small presets,
// obs 24 / action 6), one reanalysis plan of 60 observations, one full update at batch
// 256 (also at the cpu preset), each on 1 and 2 threads, and one network-policy forward
// for a single observation (in the model and in the deployed bmpc::Policy, and from the
// full training agent with its heap size). GFLOP/s counts the matrix products of the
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

// A model with the initialisation of docs/algorithm.md §1.4.
template <Dims D>
Model<D> initialised_model() {
  ModelConfig config;
  config.discount = 0.99;
  Model<D> model(config);
  Rng rng(1);
  model.initialize(rng);
  return model;
}

template <Dims D>
void BM_plan_acting(benchmark::State& state) {
  using Model = bmpc::Model<D>;
  const int threads = static_cast<int>(state.range(0));
  const Model model = initialised_model<D>();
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
  const Model model = initialised_model<D>();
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

// The deployed network policy (bmpc::Policy): the same forward without the agent.
template <Dims D>
void BM_deployed_policy(benchmark::State& state) {
  Policy<D> policy(initialised_model<D>());
  const typename Policy<D>::Obs obs = Policy<D>::Obs::Random();
  for (auto _ : state) benchmark::DoNotOptimize(policy.act(obs).data());
  report(state, flops<typename Policy<D>::Encoder>(1) + flops<typename Policy<D>::PolicyNet>(1), 1);
  state.counters["resident_KiB"] = static_cast<double>(policy.resident_bytes()) / 1024.0;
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

constexpr Dims k1M = Preset1M<24, 6>;
constexpr Dims kSmall = PresetSmall<24, 6>;
constexpr Dims kCpu = PresetCpu<24, 6>;

BENCHMARK(bench::BM_fp32_peak)->Arg(1)->Arg(2)->Iterations(1);
BENCHMARK(bench::BM_bf16_peak)->Arg(1)->Arg(2)->Iterations(1);
BENCHMARK(bench::BM_read_rate)->Arg(450 << 10)->Arg(900 << 10)->Unit(benchmark::kMicrosecond);
BENCHMARK_TEMPLATE(BM_plan_acting, k1M)->Arg(1)->Arg(2)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK_TEMPLATE(BM_plan_acting, kSmall)->Arg(1)->Arg(2)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK_TEMPLATE(BM_plan_reanalysis, k1M)->Arg(1)->Arg(2)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK_TEMPLATE(BM_plan_reanalysis, kSmall)->Arg(1)->Arg(2)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK_TEMPLATE(BM_update, k1M)->Arg(1)->Arg(2)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK_TEMPLATE(BM_update, kSmall)->Arg(1)->Arg(2)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK_TEMPLATE(BM_update, kCpu)->Arg(1)->Arg(2)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK_TEMPLATE(BM_policy_forward, k1M)->Unit(benchmark::kMicrosecond);
BENCHMARK_TEMPLATE(BM_policy_forward, kSmall)->Unit(benchmark::kMicrosecond);
BENCHMARK_TEMPLATE(BM_deployed_policy, k1M)->Unit(benchmark::kMicrosecond);
BENCHMARK_TEMPLATE(BM_deployed_policy, kSmall)->Unit(benchmark::kMicrosecond);
BENCHMARK_TEMPLATE(BM_training_agent_policy, k1M)->Unit(benchmark::kMicrosecond);

}  // namespace
