// The machine's limits, measured in the same run as the benchmarks rated against them
// (docs/performance.md, "The machine's peak"):
//   fp32_peak_gflops(T)  chains of independent fp32 FMAs on the widest vector registers
//                        the build targets (AVX-512, else AVX2 + FMA), on T threads;
//   bf16_peak_gflops(T)  the same with vdpbf16ps (bf16 pairs, fp32 accumulation) where
//                        the build targets AVX512-BF16; 0 where it does not;
//   BM_read_rate(bytes)  one thread reading a working set of `bytes` again and again: the
//                        floor of a matrix-vector chain that reads each weight once.
// No real kernel can beat these loops: they do nothing but issue the widest multiply-add
// with enough independent accumulators to cover its latency on every FMA port.
#pragma once

#include <benchmark/benchmark.h>

#include <bmpc/distributed/thread_pool.hpp>
#include <immintrin.h>
#include <chrono>
#include <cstdint>
#include <map>
#include <string>
#include <vector>

namespace bench {

// Names of the instruction sets the loops use in this build (for the reports).
inline std::string peak_isa() {
#if defined(__AVX512F__)
  std::string isa = "avx512f";
#elif defined(__AVX2__) && defined(__FMA__)
  std::string isa = "avx2+fma";
#else
  std::string isa = "none";
#endif
#if defined(__AVX512BF16__)
  isa += ", avx512bf16";
#endif
  return isa;
}

namespace detail {

// 16 accumulators (AVX-512 has 32 registers) or 12 (AVX2 has 16): more than latency ×
// ports on current cores (4–5 cycles × 2 FMA ports). acc = acc · a + b converges to a
// fixed point, so the values neither overflow nor turn denormal.
// Returns the flops done.
inline double fp32_loop(long reps, float* sink) {
#if defined(__AVX512F__)
  constexpr int n = 16;
  __m512 acc[n];
  for (int i = 0; i < n; ++i) acc[i] = _mm512_set1_ps(static_cast<float>(i));
  const __m512 a = _mm512_set1_ps(0.999999f), b = _mm512_set1_ps(1e-6f);
  for (long r = 0; r < reps; ++r) {
#pragma GCC unroll 16
    for (int i = 0; i < n; ++i) acc[i] = _mm512_fmadd_ps(acc[i], a, b);
  }
  __m512 s = acc[0];
  for (int i = 1; i < n; ++i) s = _mm512_add_ps(s, acc[i]);
  *sink = _mm512_reduce_add_ps(s);
  return 2.0 * 16 * n * static_cast<double>(reps);
#elif defined(__AVX2__) && defined(__FMA__)
  constexpr int n = 12;
  __m256 acc[n];
  for (int i = 0; i < n; ++i) acc[i] = _mm256_set1_ps(static_cast<float>(i));
  const __m256 a = _mm256_set1_ps(0.999999f), b = _mm256_set1_ps(1e-6f);
  for (long r = 0; r < reps; ++r) {
#pragma GCC unroll 12
    for (int i = 0; i < n; ++i) acc[i] = _mm256_fmadd_ps(acc[i], a, b);
  }
  __m256 s = acc[0];
  for (int i = 1; i < n; ++i) s = _mm256_add_ps(s, acc[i]);
  alignas(32) float lanes[8];
  _mm256_store_ps(lanes, s);
  *sink = lanes[0];
  return 2.0 * 8 * n * static_cast<double>(reps);
#else
  (void)reps;
  *sink = 0;
  return 0;
#endif
}

// vdpbf16ps: 32 bf16 products summed pairwise into 16 fp32 lanes, 64 flops each.
inline double bf16_loop(long reps, float* sink) {
#if defined(__AVX512BF16__)
  constexpr int n = 16;
  __m512 acc[n];
  for (int i = 0; i < n; ++i) acc[i] = _mm512_setzero_ps();
  const __m512bh a = _mm512_cvtne2ps_pbh(_mm512_set1_ps(1e-3f), _mm512_set1_ps(1e-3f));
  const __m512bh b = _mm512_cvtne2ps_pbh(_mm512_set1_ps(1e-3f), _mm512_set1_ps(1e-3f));
  for (long r = 0; r < reps; ++r) {
#pragma GCC unroll 16
    for (int i = 0; i < n; ++i) acc[i] = _mm512_dpbf16_ps(acc[i], a, b);
  }
  __m512 s = acc[0];
  for (int i = 1; i < n; ++i) s = _mm512_add_ps(s, acc[i]);
  *sink = _mm512_reduce_add_ps(s);
  return 64.0 * n * static_cast<double>(reps);
#else
  (void)reps;
  *sink = 0;
  return 0;
#endif
}

// GFLOP/s of `loop` on `threads` threads at once, for at least a second.
template <typename Loop>
double measure(int threads, Loop loop) {
  bmpc::ThreadPool pool(threads);
  std::vector<float> sinks(static_cast<std::size_t>(threads) * 16);  // a cache line each
  std::vector<double> flops(static_cast<std::size_t>(threads));
  constexpr long reps = 2'000'000;
  auto work = [&](int k) { flops[k] = loop(reps, &sinks[static_cast<std::size_t>(k) * 16]); };
  pool.run(work);  // warm-up: clocks up, threads started
  double total = 0, seconds = 0;
  const auto start = std::chrono::steady_clock::now();
  while (seconds < 1.0) {
    pool.run(work);
    for (double f : flops) total += f;
    seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  }
  volatile float keep = sinks[0];
  (void)keep;
  return total / seconds / 1e9;
}

// `loop` measured once per thread count and run, then cached (one cache per loop).
template <auto Loop>
double cached_peak(int threads) {
  static std::map<int, double> cache;
  auto [it, fresh] = cache.try_emplace(threads, 0.0);
  if (fresh) it->second = measure(threads, Loop);
  return it->second;
}

}  // namespace detail

inline double fp32_peak_gflops(int threads) { return detail::cached_peak<detail::fp32_loop>(threads); }
inline double bf16_peak_gflops(int threads) { return detail::cached_peak<detail::bf16_loop>(threads); }

// The peak rows every benchmark program starts with (register them first), in
// GFLOP/s per thread count: BENCHMARK(bench::BM_fp32_peak)->Arg(1)->Arg(2)->Iterations(1).
inline void BM_fp32_peak(benchmark::State& state) {
  const int threads = static_cast<int>(state.range(0));
  for (auto _ : state) benchmark::DoNotOptimize(fp32_peak_gflops(threads));
  state.counters["GFLOP/s"] = fp32_peak_gflops(threads);
  state.counters["threads"] = threads;
  state.SetLabel(peak_isa());
}

inline void BM_bf16_peak(benchmark::State& state) {
  const int threads = static_cast<int>(state.range(0));
#if !defined(__AVX512BF16__)
  state.SkipWithError("this build does not target AVX512-BF16 (-march=native on a machine without it)");
  for (auto _ : state) {
  }
#else
  for (auto _ : state) benchmark::DoNotOptimize(bf16_peak_gflops(threads));
  state.counters["GFLOP/s"] = bf16_peak_gflops(threads);
  state.counters["threads"] = threads;
#endif
}

// GB/s of one thread summing a cache-resident array of range(0) bytes on whole vector
// registers, and the time of one pass: no product that reads as many weights once per
// call (a forward for one sample) can take less.
inline void BM_read_rate(benchmark::State& state) {
  const std::size_t n = static_cast<std::size_t>(state.range(0)) / sizeof(float) / 64 * 64;
  std::vector<float> values(n, 1.0f);
#if defined(__AVX2__)
  __m256 acc[8];
  for (auto& a : acc) a = _mm256_setzero_ps();
  for (auto _ : state) {
    for (std::size_t i = 0; i < n; i += 64) {
      for (int j = 0; j < 8; ++j) acc[j] = _mm256_add_ps(acc[j], _mm256_loadu_ps(values.data() + i + 8 * j));
    }
    benchmark::DoNotOptimize(acc);
  }
#else
  float acc = 0;
  for (auto _ : state) {
    for (float v : values) acc += v;
    benchmark::DoNotOptimize(acc);
  }
#endif
  state.SetBytesProcessed(static_cast<std::int64_t>(state.iterations()) * static_cast<std::int64_t>(n * sizeof(float)));
}

}  // namespace bench
