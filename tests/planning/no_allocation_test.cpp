// Real-time safety: after construction, planning (acting and batch, 1 and 2 threads,
// with and without a time budget), the network-policy forward, the deployed Policy and
// the agent's act() perform no heap allocation. This executable counts every
// global operator new and, because Eigen allocates with std::malloc, every malloc-family
// call too, from all threads.

#include <catch2/catch.hpp>

#include <atomic>
#include <cstdlib>
#include <limits>
#include <new>

#include "bmpc/agent.hpp"
#include "bmpc/deploy/policy.hpp"
#include "bmpc/model.hpp"
#include "bmpc/planning/mppi.hpp"

extern "C" {
void* __libc_malloc(std::size_t);
void* __libc_calloc(std::size_t, std::size_t);
void* __libc_realloc(void*, std::size_t);
void* __libc_memalign(std::size_t, std::size_t);
}

namespace {
std::atomic<bool> counting{false};
std::atomic<long> news{0};
std::atomic<long> mallocs{0};

void count(std::atomic<long>& counter) {
  if (counting.load(std::memory_order_relaxed)) counter.fetch_add(1, std::memory_order_relaxed);
}
}  // namespace

extern "C" {
void* malloc(std::size_t n) {
  count(mallocs);
  return __libc_malloc(n);
}
void* calloc(std::size_t n, std::size_t size) {
  count(mallocs);
  return __libc_calloc(n, size);
}
void* realloc(void* p, std::size_t n) {
  count(mallocs);
  return __libc_realloc(p, n);
}
void* aligned_alloc(std::size_t alignment, std::size_t n) {
  count(mallocs);
  return __libc_memalign(alignment, n);
}
int posix_memalign(void** out, std::size_t alignment, std::size_t n) {
  count(mallocs);
  *out = __libc_memalign(alignment, n);
  return *out != nullptr ? 0 : ENOMEM;
}
}

void* operator new(std::size_t n) {
  count(news);
  if (void* p = __libc_malloc(n == 0 ? 1 : n)) return p;
  throw std::bad_alloc();
}
void* operator new[](std::size_t n) { return operator new(n); }
// Every allocation above comes from __libc_malloc, so free() is the matching release.
#pragma GCC diagnostic ignored "-Wmismatched-new-delete"
void* operator new(std::size_t n, std::align_val_t a) {
  count(news);
  if (void* p = __libc_memalign(static_cast<std::size_t>(a), n == 0 ? 1 : n)) return p;
  throw std::bad_alloc();
}
void* operator new[](std::size_t n, std::align_val_t a) { return operator new(n, a); }
void operator delete(void* p) noexcept { std::free(p); }
void operator delete[](void* p) noexcept { std::free(p); }
void operator delete(void* p, std::size_t) noexcept { std::free(p); }
void operator delete[](void* p, std::size_t) noexcept { std::free(p); }
void operator delete(void* p, std::align_val_t) noexcept { std::free(p); }
void operator delete[](void* p, std::align_val_t) noexcept { std::free(p); }
void operator delete(void* p, std::size_t, std::align_val_t) noexcept { std::free(p); }
void operator delete[](void* p, std::size_t, std::align_val_t) noexcept { std::free(p); }

using namespace bmpc;
constexpr Dims kDims = PresetSmall<24, 6>;
using SmallModel = bmpc::Model<kDims>;

// A model with the initialisation of docs/algorithm.md §1.4 (non-trivial weights everywhere but the zeroed heads).
SmallModel initialised_model() {
  ModelConfig config;
  config.discount = 0.99;
  SmallModel model(config);
  Rng rng(1);
  model.initialize(rng);
  return model;
}

namespace {
struct Counts {
  long news, mallocs;
};
template <typename F>
Counts measure(F&& f) {
  news = 0;
  mallocs = 0;
  counting = true;
  f();
  counting = false;
  return {news.load(), mallocs.load()};
}
}  // namespace

TEST_CASE("the counters see allocations", "[planning][alloc]") {
  static int* volatile sink = nullptr;  // keeps the compiler from eliding new/delete
  const Counts c = measure([] {
    sink = new int(3);
    delete sink;
    Eigen::MatrixXf m(64, 64);  // Eigen allocates through malloc
    m.setZero();
    std::free(std::malloc(16));
  });
  CHECK(c.news == 1);
  CHECK(c.mallocs >= 2);
}

TEST_CASE("planning allocates nothing after construction", "[planning][alloc]") {
  const int threads = GENERATE(1, 2);
  INFO("threads " << threads);
  // The spec's planner and a reanalysis batch of 60 observations; in the aarch64 build,
  // whose emulator plans some hundred times slower, a light planner and 2 observations
  // (the same code: every size is a run-time size).
  MppiConfig config;
#ifdef BMPC_TEST_UNDER_EMULATOR
  constexpr int kBatch = 2;
  config.num_samples = 64;
  config.num_elites = 8;
  config.num_pi_trajs = 4;
  config.iterations = 2;
#else
  constexpr int kBatch = 60;
#endif
  const SmallModel model = initialised_model();
  ThreadPool pool(threads);
  Mppi<SmallModel> planner(model, config, pool, kBatch, 3);
  nn::Batch<float, 24> obs = nn::Batch<float, 24>::Random(24, kBatch);
  nn::Batch<float, 6> mean(6, kBatch), stdev(6, kBatch);
  nn::Batch<float, 1> value(1, kBatch);

  const Counts acting = measure([&] {
    for (int step = 0; step < 5; ++step) {
      planner.plan(model, obs.col(0),
                   {.first_step = step == 0, .noise = step % 2 == 0 ? Noise::none : Noise::explore,
                    .budget = step >= 3 ? std::chrono::milliseconds(1) : std::chrono::milliseconds(0)});
    }
  });
  CHECK(acting.news == 0);
  CHECK(acting.mallocs == 0);

  const Counts batch = measure([&] { planner.plan_batch(model, obs, mean, stdev, value); });
  CHECK(batch.news == 0);
  CHECK(batch.mallocs == 0);
  CHECK(mean.allFinite());
}

TEST_CASE("the network-policy forward allocates nothing", "[planning][alloc]") {
  const SmallModel model = initialised_model();
  auto ws = model.make_workspace(1);
  nn::Batch<float, 24> obs = nn::Batch<float, 24>::Random(24, 1);
  nn::Batch<float, 64> z(64, 1);
  nn::Batch<float, 6> action(6, 1);
  const Counts c = measure([&] {
    for (int i = 0; i < 10; ++i) {
      model.encode(obs, z, ws);
      model.policy_mean(z, action, ws);
    }
  });
  CHECK(c.news == 0);
  CHECK(c.mallocs == 0);
}

TEST_CASE("the deployed policy's act allocates nothing", "[deploy][alloc]") {
  const SmallModel model = initialised_model();
  const auto precision = GENERATE(nn::Precision::fp32, nn::Precision::bf16);
  Policy<kDims> policy(model, precision);
  Policy<kDims>::Obs obs = Policy<kDims>::Obs::Random();
  Policy<kDims>::Obs bad = obs;
  bad(3) = std::numeric_limits<float>::quiet_NaN();
  float sum = 0;
  const Counts c = measure([&] {
    for (int i = 0; i < 10; ++i) sum += policy.act(obs)(0);
    sum += policy.act(bad)(0);  // rejected, still no allocation
  });
  CHECK(c.news == 0);
  CHECK(c.mallocs == 0);
  CHECK(std::isfinite(sum));
  CHECK(policy.rejected() == 1);
}

TEST_CASE("the agent's act allocates nothing after its first plan", "[agent][alloc]") {
  AgentConfig config;
  config.episode_length = 50;
  ThreadPool pool(2);
  Agent<kDims> agent(config, 1000, pool);
  Agent<kDims>::Obs obs = Agent<kDims>::Obs::Random();
  const Counts c = measure([&] {
    agent.act(obs, {.first_step = true});
    agent.act(obs, {.noise = Noise::none, .budget = std::chrono::milliseconds(2)});
    agent.act(obs, {.policy = ActingPolicy::network});
    agent.act(obs, {.policy = ActingPolicy::network, .noise = Noise::none});
    agent.act(obs, {.policy = ActingPolicy::random});
  });
  CHECK(c.news == 0);
  CHECK(c.mallocs == 0);
}

TEST_CASE("the online actor's act and observe allocate nothing, also while the learner publishes", "[agent][alloc]") {
  AgentConfig config;
  config.episode_length = 50;
  config.planner.num_samples = 64;  // light plans: what allocates does not depend on their size
  config.planner.num_elites = 8;
  config.planner.num_pi_trajs = 4;
  config.planner.iterations = 2;
  Agent<kDims> agent(config, 1000);
  online::TransitionQueue<kDims> queue(8);  // fills: a refused record allocates nothing either
  online::WeightExchange<Agent<kDims>::Model> weights(agent.model());
  ThreadPool pool(2);
  Actor<kDims> actor(agent, weights, queue, pool);
  Agent<kDims>::Obs obs = Agent<kDims>::Obs::Random();
  actor.begin_episode(obs, 0);
  actor.act(obs, {.first_step = true});  // the first plan sizes the planner's scratch
  weights.publish(agent.model(), 1);
  Agent<kDims>::Obs bad = obs;
  bad(0) = std::numeric_limits<float>::quiet_NaN();
  const Counts c = measure([&] {
    for (int t = 0; t < 20; ++t) {
      if (t % 5 == 0) weights.publish(agent.model(), t + 2);  // a new snapshot, taken before a plan
      actor.act(obs, {.budget = std::chrono::milliseconds(2)});
      actor.observe(obs, 0.5f, false, t == 19);
    }
    actor.act(bad);  // held, not thrown
    actor.act(obs, {.policy = ActingPolicy::network});
    actor.act(obs, {.policy = ActingPolicy::random});
    actor.drop_episode();
  });
  CHECK(c.news == 0);
  CHECK(c.mallocs == 0);
  CHECK(queue.dropped() > 0);
  CHECK(actor.held_actions() == 1);
  CHECK(actor.snapshots() == 4);  // version 1 and 2 came before one act: the newest is taken
}
