#pragma once
/// \file
/// \brief Parameter initialisation (docs/algorithm.md §1.4): Linear weights ~ truncated normal
/// (std 0.02, cut at ±2 in absolute value, as PyTorch's `trunc_normal_`), biases 0,
/// LayerNorm gain 1 and bias 0, optionally a zeroed last layer; or PyTorch's default
/// Linear initialisation, which the reference code leaves on its value ensemble.

#include <cmath>

#include "bmpc/core/error.hpp"
#include "bmpc/math/random.hpp"
#include "bmpc/nn/tensor.hpp"

namespace bmpc::nn {

/// How Linear weights and biases are drawn.
enum class InitScheme {
  truncated_normal,  ///< weight ~ N(0, std²) cut to [-bound, bound], bias 0 (the default)
  torch_default,     ///< weight and bias ~ U(±1/√fan_in), PyTorch's nn.Linear default
};

/// What happens to the last Linear layer of a network.
enum class LastLayer {
  keep,         ///< initialised like every other layer
  zero,         ///< weight and bias 0 (the default for the reward and value nets)
  zero_weight,  ///< weight 0, bias as initialised (the reference code's value nets)
};

/// \brief How a network's parameters are initialised (see init_linear).
struct InitOptions {
  InitScheme scheme = InitScheme::truncated_normal;  ///< how weights and biases are drawn
  double std = 0.02;    ///< standard deviation of the truncated normal
  double bound = 2.0;   ///< absolute truncation bound, as trunc_normal_(a=-2, b=2)
  LastLayer last_layer = LastLayer::keep;  ///< what happens to the network's last Linear layer

  /// Throws ConfigError unless std and bound are positive.
  void validate() const {
    if (!(std > 0.0) || !(bound > 0.0)) {
      throw ConfigError("InitOptions: std and bound must be positive");
    }
  }
};

/// One sample of N(0, std²) conditioned on [-bound, bound] (by rejection).
inline double truncated_normal(Rng& rng, double std, double bound) {
  for (;;) {
    const double x = std * rng.normal();
    if (x >= -bound && x <= bound) return x;
  }
}

/// Initialises one Linear layer's weight (out × in) and bias (out).
template <typename S>
void init_linear(S* weight, S* bias, Index in, Index out, Rng& rng, bool is_last,
                 const InitOptions& options) {
  const Index weights = in * out;
  if (options.scheme == InitScheme::truncated_normal) {
    for (Index i = 0; i < weights; ++i) {
      weight[i] = static_cast<S>(truncated_normal(rng, options.std, options.bound));
    }
    for (Index i = 0; i < out; ++i) bias[i] = S(0);
  } else {
    const double limit = 1.0 / std::sqrt(static_cast<double>(in));
    for (Index i = 0; i < weights; ++i) {
      weight[i] = static_cast<S>(limit * (2.0 * rng.uniform() - 1.0));
    }
    for (Index i = 0; i < out; ++i) bias[i] = static_cast<S>(limit * (2.0 * rng.uniform() - 1.0));
  }
  if (is_last && options.last_layer != LastLayer::keep) {
    for (Index i = 0; i < weights; ++i) weight[i] = S(0);
    if (options.last_layer == LastLayer::zero) {
      for (Index i = 0; i < out; ++i) bias[i] = S(0);
    }
  }
}

}  // namespace bmpc::nn
