#pragma once
/// \file
/// \brief The policy head (docs/algorithm.md §1.3): how the policy network's outputs
/// (μ_raw, s_raw) become a mean, a log standard deviation, a sampled action and its
/// log-probability. Acting, planning, the TD target, the policy loss and the deployed
/// policy all go through these functions.

#include <algorithm>
#include <cmath>

#include "bmpc/math/gaussian.hpp"
#include "bmpc/nn/tensor.hpp"

namespace bmpc::policy_head {

/// The mean action tanh(μ_raw).
template <typename S>
S mean(S mu_raw) noexcept {
  return std::tanh(mu_raw);
}

/// ∂ mean / ∂ μ_raw = 1 - mean².
template <typename S>
S mean_derivative(S mean_value) noexcept {
  return S(1) - mean_value * mean_value;
}

/// The sampled action clamp(mean + σ ε, -1, 1).
template <typename S>
S action(S mean_value, S sigma, S eps) noexcept {
  return std::clamp(mean_value + sigma * eps, S(-1), S(1));
}

/// One dimension's term of the sample's Gaussian log-probability, -½ ε² - log σ - c
/// with c the reference's ½ log 2π (no clamp correction).
template <typename S>
S log_prob_term(S eps, S log_std) noexcept {
  return S(-0.5) * eps * eps - log_std - static_cast<S>(log_prob_constant);
}

/// \brief Samples a batch: for every column j and dimension i of `out` ((μ_raw; s_raw),
/// 2A × n), action = clamp(tanh(μ_raw) + σ ε, -1, 1) with log σ squashed into `bounds`;
/// optionally also writes the mean and σ.
template <int A, typename Out, typename Eps, typename Action, typename Mean = std::nullptr_t,
          typename Std = std::nullptr_t>
void sample(const Out& out, const Eps& eps, const LogStdBounds& bounds, Action& action_out,
            Mean* mean_out = nullptr, Std* std_out = nullptr) noexcept {
  using S = typename Out::Scalar;
  for (nn::Index j = 0; j < out.cols(); ++j) {
    for (int i = 0; i < A; ++i) {
      const S mu = mean(out(i, j));
      const S sigma = std::exp(bounds.squash(out(A + i, j)));
      action_out(i, j) = action(mu, sigma, eps(i, j));
      if constexpr (!std::is_same_v<Mean, std::nullptr_t>) {
        if (mean_out != nullptr) (*mean_out)(i, j) = mu;
      }
      if constexpr (!std::is_same_v<Std, std::nullptr_t>) {
        if (std_out != nullptr) (*std_out)(i, j) = sigma;
      }
    }
  }
}

/// The deterministic action tanh(μ_raw) of a batch of outputs (2A × n) into `mean_out` (A × n).
template <int A, typename Out, typename Mean>
void mean_action(const Out& out, Mean& mean_out) noexcept {
  mean_out = out.template topRows<A>().array().tanh().matrix();
}

}  // namespace bmpc::policy_head
