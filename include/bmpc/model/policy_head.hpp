#pragma once
/// \file
/// \brief The policy heads (docs/algorithm.md §1.3, docs/recipes.md §3.2): how the policy
/// network's outputs (μ_raw, s_raw) become a mean, a log standard deviation, a sampled
/// action and its log-probability, for BMPC's clamped head and TD-MPC2's tanh-squashed
/// one. Acting, planning, the TD target, the policy losses and the deployed policy all
/// go through these functions.

#include <algorithm>
#include <cmath>

#include "bmpc/math/gaussian.hpp"
#include "bmpc/model/config.hpp"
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

/// The sampled action clamp(mean + σ ε, -1, 1) of BMPC's head.
template <typename S>
S action(S mean_value, S sigma, S eps) noexcept {
  return std::clamp(mean_value + sigma * eps, S(-1), S(1));
}

/// \brief One action dimension's sample: for BMPC's head a = clamp(tanh(μ_raw) + σ ε,
/// -1, 1); for TD-MPC2's a = tanh(u), u = μ_raw + σ ε (no clamp).
template <typename S>
S action(HeadKind kind, S mu_raw, S sigma, S eps) noexcept {
  return kind == HeadKind::bmpc ? action(mean(mu_raw), sigma, eps) : std::tanh(mu_raw + sigma * eps);
}

/// One dimension's tanh correction of TD-MPC2's log-probability, -log(max(1 - a², 0) + 1e-6).
template <typename S>
S tanh_correction(S a) noexcept {
  return -std::log(std::max(S(1) - a * a, S(0)) + S(1e-6));
}

/// ∂ tanh_correction(tanh(u)) / ∂u at a = tanh(u): 2 a (1 - a²) / (1 - a² + 1e-6) where
/// 1 - a² > 0, else 0 (the max's flat side).
template <typename S>
S tanh_correction_derivative(S a) noexcept {
  const S r = S(1) - a * a;
  return r > S(0) ? S(2) * a * r / (r + S(1e-6)) : S(0);
}

/// One dimension's term of the sample's Gaussian log-probability, -½ ε² - log σ - c
/// with c the reference's ½ log 2π (no clamp correction).
template <typename S>
S log_prob_term(S eps, S log_std) noexcept {
  return S(-0.5) * eps * eps - log_std - static_cast<S>(log_prob_constant);
}

/// \brief Samples a batch: for every column j and dimension i of `out` ((μ_raw; s_raw),
/// 2A × n), the head's action with log σ squashed into `bounds`; optionally also writes
/// the mean tanh(μ_raw) and σ.
template <int A, typename Out, typename Eps, typename Action, typename Mean = std::nullptr_t,
          typename Std = std::nullptr_t>
void sample(HeadKind kind, const Out& out, const Eps& eps, const LogStdBounds& bounds, Action& action_out,
            Mean* mean_out = nullptr, Std* std_out = nullptr) noexcept {
  using S = typename Out::Scalar;
  for (nn::Index j = 0; j < out.cols(); ++j) {
    for (int i = 0; i < A; ++i) {
      const S mu = mean(out(i, j));
      const S sigma = std::exp(bounds.squash(out(A + i, j)));
      action_out(i, j) = kind == HeadKind::bmpc ? action(mu, sigma, eps(i, j)) : std::tanh(out(i, j) + sigma * eps(i, j));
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
