// What the benchmarks count as work: the networks' matrix products, 2 · in · out per
// sample and layer forward, three times that for forward + backward (docs/performance.md).
#pragma once

#include <bmpc/nn/tensor.hpp>
#include <bmpc/planning/config.hpp>

namespace bench {

using bmpc::nn::Index;

// One forward of network `Net` over `columns` samples.
template <typename Net>
double flops(Index columns) {
  double f = 0;
  for (std::size_t i = 0; i < Net::num_layers; ++i) f += 2.0 * Net::widths[i] * Net::widths[i + 1];
  return f * static_cast<double>(columns);
}

// One plan of `observations` observations (docs/algorithm.md §3): every iteration's
// samples rolled out H steps through dynamics and reward and scored by two value nets,
// the policy-prior rollouts, and the encoder.
template <typename M>
double plan_flops(const bmpc::MppiConfig& c, Index observations) {
  const double per_sample = c.horizon * (flops<typename M::Dynamics>(1) + flops<typename M::Reward>(1)) +
                            2 * flops<typename M::Value>(1);
  const double prior = c.num_pi_trajs * c.horizon * (flops<typename M::Policy>(1) + flops<typename M::Dynamics>(1));
  return observations *
         (c.iterations_for(M::action_dim) * c.num_samples * per_sample + prior + flops<typename M::Encoder>(1));
}

// One update on `b` sequences of horizon `h`: the TD target (inference), the model's and
// the policy's forward + backward.
template <typename M>
double update_flops(Index h, Index b) {
  const Index n = h * b;
  const double td = flops<typename M::Encoder>((h + 1) * b) + flops<typename M::Policy>(n) +
                    flops<typename M::Reward>(n) + flops<typename M::Dynamics>(n) + 2 * flops<typename M::Value>(n);
  const double model = 3 * (flops<typename M::Encoder>(b) + flops<typename M::Dynamics>(n) +
                            flops<typename M::Reward>(n) + 2 * flops<typename M::Value>(n));
  return td + model + 3 * flops<typename M::Policy>(n);
}

}  // namespace bench
