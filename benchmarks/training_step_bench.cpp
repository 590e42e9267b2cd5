// One whole training step of the agent, as the trainer runs it on average after the seed
// phase (docs/algorithm.md §4): an acting plan with exploration noise, one update at
// batch 256, and every `reanalyze_interval`-th update (10) the lazy reanalysis of 60
// observations — so a tenth of one per step. The buffer holds random episodes; the
// work per step does not depend on what they contain.
//
// Sizes: bmpc-train's `cpu` preset at cartpole's (5/1) and walker's (24/6) observation and
// action sizes, and the library's `small` and `1M` presets at walker's. Arguments: the
// threads, and 0 for fp32 or 1 for bf16 plans (AgentConfig::precision; the label names the
// bf16 kernel). Rows report steps/s, GFLOP/s of the network products, and the machine's
// fp32 peak at the same thread count (peak.hpp), measured in the same run.
//
// BM_update_traffic counts what one update sends through the communicator of a run
// across N processes (docs/distributed.md), for N = 2, 8 and 64: the values reduced and
// the number of reductions. tools/mpi_projection.py turns them and the step times into
// the projected speed-up of N ranks.
//
//   bmpc_bench_training_step --benchmark_counters_tabular=true

#include <benchmark/benchmark.h>

#include <bmpc/bmpc.hpp>

#include "flops.hpp"
#include "peak.hpp"

namespace {

using namespace bmpc;
using nn::Index;
using bench::plan_flops;
using bench::update_flops;

// Four random 500-step episodes with planned-looking records.
template <Dims D>
void add_random_episodes(Agent<D>& agent) {
  const AgentConfig& c = agent.config();
  Episode<D.obs, D.action> episode;
  for (int e = 0; e < 4; ++e) {
    episode.begin(Observation<D.obs>::Random());
    for (int t = 0; t < c.episode_length; ++t) {
      const Eigen::Matrix<float, D.action, 1> a = Eigen::Matrix<float, D.action, 1>::Random();
      episode.append(Observation<D.obs>::Random(), a, 0.5f, a, Eigen::Matrix<float, D.action, 1>::Constant(0.3f),
                     10.0f);
    }
    agent.observe(episode);
  }
}

template <Dims D>
void BM_training_step(benchmark::State& state) {
  const int threads = static_cast<int>(state.range(0));
  ThreadPool pool(threads);
  AgentConfig config;
  config.episode_length = 500;
  if (state.range(1) == 1) {
    config.precision = nn::Precision::bf16;
    state.SetLabel(nn::choose_bf16_kernel() == nn::Bf16Kernel::hardware ? "bf16, avx512bf16" : "bf16, emulated");
  }
  Agent<D> agent(config, 100'000, pool);
  const AgentConfig& c = agent.config();
  add_random_episodes(agent);
  const Observation<D.obs> obs = Observation<D.obs>::Random();
  for (int i = 0; i < c.reanalyze_interval; ++i) {  // warm-up: first plans and updates
    agent.act(obs, {.first_step = i == 0});
    agent.update();
  }
  for (auto _ : state) {
    benchmark::DoNotOptimize(agent.act(obs).action.data());
    benchmark::DoNotOptimize(agent.update().model.total);
  }

  using M = typename Agent<D>::Model;
  const double per_step =
      plan_flops<M>(c.planner, 1) + update_flops<M>(c.planner.horizon, c.batch_size) +
      plan_flops<M>(c.planner, Index{c.reanalyze_batch_size} * c.reanalyze_horizon) /
          static_cast<double>(c.reanalyze_interval);
  state.counters["steps/s"] = benchmark::Counter(1.0, benchmark::Counter::kIsIterationInvariantRate);
  state.counters["GFLOP/s"] = benchmark::Counter(per_step / 1e9, benchmark::Counter::kIsIterationInvariantRate);
  state.counters["peak"] = bench::fp32_peak_gflops(threads);
  state.counters["threads"] = threads;
}

// Rank 0 of a group of `size` processes that hold the same values: it moves nothing and
// counts what it is given (a sum is `size` times the values, a mean the values).
class CountingGroup final : public Communicator {
 public:
  explicit CountingGroup(int size) : size_(size) {}
  int rank() const noexcept override { return 0; }
  int size() const noexcept override { return size_; }
  void allreduce_sum(std::span<float> values) override { sum(values); }
  void allreduce_sum(std::span<double> values) override { sum(values); }
  void broadcast(std::span<std::byte>, int) override {}
  void gather(std::span<const double> mine, std::span<double> all, int) override {
    for (std::size_t i = 0; i < all.size(); ++i) all[i] = mine[i % mine.size()];
  }
  void barrier() override {}
  void reset() { bytes = 0, calls = 0; }
  double bytes = 0;  ///< bytes of the values summed
  double calls = 0;  ///< sum-allreduce calls

 private:
  template <typename S>
  void sum(std::span<S> values) {
    for (S& v : values) v *= static_cast<S>(size_);
    bytes += static_cast<double>(values.size_bytes());
    calls += 1;
  }
  int size_;
};

// The values one update reduces across `range(0)` ranks, in bytes, and the number of
// reductions (the gradients and losses, and the running scale's batch values of every rank).
template <Dims D>
void BM_update_traffic(benchmark::State& state) {
  ThreadPool pool(1);
  AgentConfig config;
  config.episode_length = 500;
  config.reanalyze_interval = 1 << 30;  // updates only: reanalysis moves nothing
  Agent<D> agent(config, 10'000, pool);
  add_random_episodes(agent);
  CountingGroup group(static_cast<int>(state.range(0)));
  train_together(agent, group);
  agent.update();
  group.reset();
  for (auto _ : state) benchmark::DoNotOptimize(agent.update().model.total);
  const auto updates = static_cast<double>(state.iterations());
  state.counters["ranks"] = static_cast<double>(state.range(0));
  state.counters["MB/update"] = group.bytes / updates / 1e6;
  state.counters["reductions"] = group.calls / updates;
  using M = typename Agent<D>::Model;
  state.counters["params"] = static_cast<double>(M::model_param_count + M::num_policies * M::policy_param_count);
}

// Iterations are a multiple of the reanalysis interval, so each row holds whole cycles.
#define BMPC_TRAINING_STEP(D, cycles)                                                                 \
  BENCHMARK_TEMPLATE(BM_training_step, D)                                                          \
      ->ArgsProduct({{1, 2}, {0, 1}})                                                               \
      ->Iterations(10 * (cycles))                                                                   \
      ->UseRealTime()                                                                               \
      ->Unit(benchmark::kMillisecond)

BENCHMARK(bench::BM_fp32_peak)->Arg(1)->Arg(2)->Iterations(1);
BMPC_TRAINING_STEP((bmpc::PresetCpu<5, 1>), 6);
BMPC_TRAINING_STEP((bmpc::PresetCpu<24, 6>), 6);
BMPC_TRAINING_STEP((PresetSmall<24, 6>), 3);
BMPC_TRAINING_STEP((Preset1M<24, 6>), 2);

#define BMPC_UPDATE_TRAFFIC(D) \
  BENCHMARK_TEMPLATE(BM_update_traffic, D)->Arg(2)->Arg(8)->Arg(64)->Iterations(2)->Unit(benchmark::kMillisecond)
BMPC_UPDATE_TRAFFIC((bmpc::PresetCpu<5, 1>));
BMPC_UPDATE_TRAFFIC((bmpc::PresetCpu<24, 6>));
BMPC_UPDATE_TRAFFIC((PresetSmall<24, 6>));
BMPC_UPDATE_TRAFFIC((Preset1M<24, 6>));
BMPC_UPDATE_TRAFFIC((Preset5M<24, 6>));

}  // namespace
