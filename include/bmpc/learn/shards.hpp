#pragma once
/// \file
/// \brief The split of an update's batch over the threads of a pool (docs/design.md,
/// "The update on several threads"): one shard of sequences per thread, each with its
/// own copy of its columns and everything it writes, run fork-join, and the shards'
/// arenas summed in shard order.

#include <algorithm>
#include <cstddef>
#include <exception>
#include <utility>
#include <vector>

#include "bmpc/distributed/thread_pool.hpp"
#include "bmpc/math/random.hpp"
#include "bmpc/model/training_batch.hpp"
#include "bmpc/nn/tensor.hpp"

namespace bmpc::learn {

/// What every shard has: its sequences, its weight and its generator.
/// \tparam S scalar type
template <typename S>
struct ShardBase {
  nn::Index first = 0;            ///< the first of its sequences in the batch
  nn::Index size = 0;             ///< its sequences: [first, first + size)
  S weight = 1;                   ///< size / batch size
  Rng own_rng;                    ///< dropout with several shards
  Rng* rng = nullptr;             ///< dropout: own_rng, or the learner's generator (see Shards::prepare)
  std::exception_ptr error;       ///< what its part of an update threw
};

/// \brief The shards of the updates of one learner, grown on demand and reused.
/// \tparam Shard derived from ShardBase
template <typename Shard>
class Shards {
 public:
  /// Runs on `pool` (not owned), or on the calling thread when null.
  void set_pool(ThreadPool* pool) noexcept { pool_ = pool; }
  /// Shard `s`.
  Shard& operator[](int s) noexcept { return shards_[static_cast<std::size_t>(s)]; }
  /// Shard `s`.
  const Shard& operator[](int s) const noexcept { return shards_[static_cast<std::size_t>(s)]; }
  /// Appends a shard and returns it, to be sized by the caller.
  Shard& add() { return shards_.emplace_back(); }
  /// Shard 0 as the whole batch, drawing from `rng` (the public step functions).
  Shard& single(Rng& rng) noexcept {
    shards_[0].rng = &rng;
    return shards_[0];
  }

  /// The shards of an update of `b` sequences: one per thread of the pool, at most one
  /// per sequence. Shard s holds sequences [first, first + size), weight size / b. With
  /// several shards and dropout, each draws its masks from its own generator, seeded here
  /// from `rng` (without dropout `rng` is the one-thread stream). `make` sizes a new shard.
  template <typename Make>
  int prepare(nn::Index b, bool dropout, Rng& rng, Make make) {
    const int count = pool_ == nullptr ? 1 : static_cast<int>(std::min<nn::Index>(pool_->size(), b));
    while (static_cast<int>(shards_.size()) < count) make(add());
    for (int s = 0; s < count; ++s) {
      Shard& sh = (*this)[s];
      sh.first = b * s / count;
      sh.size = b * (s + 1) / count - sh.first;
      sh.weight = static_cast<decltype(sh.weight)>(static_cast<double>(sh.size) / static_cast<double>(b));
      if (count == 1 || !dropout) {
        sh.rng = &rng;  // drawn from only with dropout, so never by two threads at once
      } else {
        sh.own_rng.seed(rng());
        sh.rng = &sh.own_rng;
      }
    }
    return count;
  }

  /// f(shard) for the first `count` shards, on the pool's threads when there are several;
  /// an exception of a shard (an allocation on the first update) reaches the caller.
  template <typename F>
  void run(int count, F&& f) {
    if (count == 1) {
      f(shards_[0]);
      return;
    }
    auto each = [&](int s) {
      if (s >= count) return;
      Shard& sh = (*this)[s];
      try {
        f(sh);
      } catch (...) {
        sh.error = std::current_exception();
      }
    };
    pool_->run(each);
    for (int s = 0; s < count; ++s) {
      if (std::exception_ptr e = std::exchange((*this)[s].error, nullptr)) std::rethrow_exception(e);
    }
  }

  /// Shard 0's arena (picked by `arena`) becomes Σ_s weight_s · arena_s, added in shard
  /// order; the threads split the parameters (split), so the result does not depend on them.
  template <typename Pick>
  void reduce(int count, Pick arena) {
    auto* total = arena(shards_[0]).data();
    split(arena(shards_[0]).size(), [&](nn::Index first, nn::Index size) {
      const nn::Index end = first + size;
      for (nn::Index i = first; i < end; ++i) total[i] *= shards_[0].weight;
      for (int s = 1; s < count; ++s) {
        const auto w = (*this)[s].weight;
        const auto* g = arena((*this)[s]).data();
        for (nn::Index i = first; i < end; ++i) total[i] += w * g[i];
      }
    });
  }

  /// f(first, count) for one part of [0, size) per thread of the pool, in parallel (all
  /// of it on the calling thread without a pool; no call for an empty part): an
  /// elementwise pass over parameters.
  /// Parts start at multiples of 16 elements, so that threads share no cache line of
  /// float data and every part but the first starts where a vector register's load does.
  template <typename F>
  void split(nn::Index size, F&& f) {
    const int threads = pool_ == nullptr ? 1 : pool_->size();
    if (threads == 1) {
      if (size > 0) f(nn::Index{0}, size);
      return;
    }
    const auto bound = [&](int t) { return t == threads ? size : size * t / threads / 16 * 16; };
    auto part = [&](int t) {
      const nn::Index first = bound(t), end = bound(t + 1);
      if (first < end) f(first, end - first);
    };
    pool_->run(part);
  }

 private:
  std::vector<Shard> shards_;
  ThreadPool* pool_ = nullptr;
};

/// Columns t · stride + [first, first + count) of a time-major batch, for every step t,
/// into `to` (resized to steps · count columns).
template <typename M>
void take_columns(const M& from, nn::Index steps, nn::Index stride, nn::Index first, nn::Index count, M& to) {
  to.resize(from.rows(), steps * count);
  for (nn::Index t = 0; t < steps; ++t) to.middleCols(t * count, count) = from.middleCols(t * stride + first, count);
}

/// The sequences [first, first + count) of `from`, as a batch of their own.
template <Dims D, typename S>
void take_sequences(const TrainingBatch<D, S>& from, nn::Index first, nn::Index count, TrainingBatch<D, S>& to) {
  const int h = from.horizon;
  to.horizon = h;
  to.size = count;
  take_columns(from.obs, h + 1, from.size, first, count, to.obs);
  take_columns(from.action, h, from.size, first, count, to.action);
  take_columns(from.reward, h, from.size, first, count, to.reward);
  if (from.terminated.cols() == nn::Index{h} * from.size) {
    take_columns(from.terminated, h, from.size, first, count, to.terminated);
  }
  take_columns(from.expert_mean, h, from.size, first, count, to.expert_mean);
  take_columns(from.expert_std, h, from.size, first, count, to.expert_std);
}

}  // namespace bmpc::learn
