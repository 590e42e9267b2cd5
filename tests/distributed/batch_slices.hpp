#pragma once
// A rank's share of a training batch: some of its sequences, in TrainingBatch's
// time-major layout (column t · size + b holds step t of sequence b).

#include "bmpc/model/training_batch.hpp"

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

}  // namespace bmpc::test
