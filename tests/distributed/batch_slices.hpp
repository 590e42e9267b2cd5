#pragma once
// A rank's share of a training batch: some of its sequences, in TrainingBatch's
// time-major layout (column t · size + b holds step t of sequence b).

#include <tuple>

#include "bmpc/model/training_batch.hpp"
#include "support/finite_difference.hpp"

namespace bmpc::test {

// Columns t · size + b of `full`, t < steps, for the sequences [first, first + count).
template <typename M>
M columns(const M& full, int steps, nn::Index size, nn::Index first, nn::Index count) {
  M out(full.rows(), steps * count);
  for (int t = 0; t < steps; ++t) out.middleCols(t * count, count) = full.middleCols(t * size + first, count);
  return out;
}

// The sequences [first, first + count) of `full` as a batch of their own.
template <Dims D, typename S>
TrainingBatch<D, S> sequences(const TrainingBatch<D, S>& full, nn::Index first, nn::Index count) {
  TrainingBatch<D, S> out;
  out.resize(full.horizon, count);
  const int h = full.horizon;
  out.obs = columns(full.obs, h + 1, full.size, first, count);
  out.action = columns(full.action, h, full.size, first, count);
  out.reward = columns(full.reward, h, full.size, first, count);
  out.terminated = columns(full.terminated, h, full.size, first, count);
  out.expert_mean = columns(full.expert_mean, h, full.size, first, count);
  out.expert_std = columns(full.expert_std, h, full.size, first, count);
  return out;
}

// A random batch of `size` sequences of `h` steps (no terminations) and the update's
// value-target and policy noise: the same on every rank that draws it from the same seed.
template <Dims D>
std::tuple<TrainingBatch<D, double>, nn::Batch<double, D.action>, nn::Batch<double, D.action>> random_update(
    int h, nn::Index size, Rng& rng) {
  TrainingBatch<D, double> batch;
  batch.resize(h, size);
  fill_normal(batch.obs, rng);
  fill_normal(batch.action, rng, 0.5);
  fill_normal(batch.reward, rng, 2.0);
  batch.terminated.setZero();
  fill_normal(batch.expert_mean, rng, 0.4);
  for (nn::Index i = 0; i < batch.expert_std.size(); ++i) batch.expert_std.data()[i] = 0.2 + rng.uniform();
  nn::Batch<double, D.action> td(D.action, h * size), pi(D.action, h * size);
  fill_normal(td, rng);
  fill_normal(pi, rng);
  return {batch, td, pi};
}

}  // namespace bmpc::test
