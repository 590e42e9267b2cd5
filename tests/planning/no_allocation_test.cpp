// Real-time safety: after construction, planning (acting and batch, 1 and 2 threads) and
// the network-policy forward perform no heap allocation. This executable counts every
// global operator new and, because Eigen allocates with std::malloc, every malloc-family
// call too, from all threads.

#include <catch2/catch.hpp>

#include <atomic>
#include <cstdlib>
#include <new>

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
using Model = WorldModel<PresetSmall<24, 6>>;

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
  Model model(ModelConfig{}, 1);
  MppiConfig config;
  config.threads = threads;
  Mppi<Model> planner(model, config, 60, 3);
  nn::Batch<float, 24> obs = nn::Batch<float, 24>::Random(24, 60);
  nn::Batch<float, 6> mean(6, 60), stdev(6, 60);
  nn::Batch<float, 1> value(1, 60);

  const Counts acting = measure([&] {
    for (int step = 0; step < 5; ++step) planner.plan(model, obs.col(0), step == 0, step % 2 == 0);
  });
  CHECK(acting.news == 0);
  CHECK(acting.mallocs == 0);

  const Counts batch = measure([&] { planner.plan_batch(model, obs, mean, stdev, value); });
  CHECK(batch.news == 0);
  CHECK(batch.mallocs == 0);
  CHECK(mean.allFinite());
}

TEST_CASE("the network-policy forward allocates nothing", "[planning][alloc]") {
  Model model(ModelConfig{}, 1);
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
