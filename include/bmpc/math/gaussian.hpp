#pragma once
/// \file
/// \brief The policy's Gaussian maths (docs/algorithm.md §1.3 and §4): the log-std squashing,
/// the sample log-probability, the scaled entropy, and KL(policy ‖ expert), each with
/// the derivatives the policy loss needs.

#include <cmath>

#include "bmpc/core/error.hpp"

namespace bmpc {

/// The reference implementation's value of ½ log 2π (it differs from the exact value by
/// 1.6e-8; the golden data follow this one).
inline constexpr double log_prob_constant = 0.9189385175704956;
/// ε of the scaled entropy's ratio, -log p · (A log p) / (log p + ε).
inline constexpr double entropy_ratio_epsilon = 1e-8;

/// \brief Bounds [lo, hi] of a policy's log standard deviation.
struct LogStdBounds {
  double lo = -3.0;  ///< lowest log σ
  double hi = 1.0;   ///< highest log σ

  /// Throws ConfigError unless lo and hi are finite with lo < hi.
  void validate() const {
    if (!(lo < hi) || !std::isfinite(lo) || !std::isfinite(hi)) {
      throw ConfigError("LogStdBounds: need finite lo < hi");
    }
  }

  /// log σ = lo + ½ (hi - lo) (tanh(s) + 1).
  template <typename S>
  S squash(S s_raw) const noexcept {
    return static_cast<S>(lo) + S(0.5) * static_cast<S>(hi - lo) * (std::tanh(s_raw) + S(1));
  }
  /// ∂ log σ / ∂ s = ½ (hi - lo) (1 - tanh²(s)).
  template <typename S>
  S squash_derivative(S s_raw) const noexcept {
    const S t = std::tanh(s_raw);
    return S(0.5) * static_cast<S>(hi - lo) * (S(1) - t * t);
  }

  /// Equal when both bounds are.
  friend bool operator==(const LogStdBounds&, const LogStdBounds&) = default;
};

/// One dimension's KL( N(μp, σp²) ‖ N(μq, σq²) ) = ½ (r + t - 1 - log r),
/// r = (σp / σq)², t = ((μp - μq) / σq)².
template <typename S>
S kl_normal(S mu_p, S log_std_p, S mu_q, S std_q) noexcept {
  const S ratio = std::exp(log_std_p) / std_q;
  const S r = ratio * ratio;
  const S d = (mu_p - mu_q) / std_q;
  return S(0.5) * (r + d * d - S(1) - std::log(r));
}

/// ∂KL/∂μp = (μp - μq) / σq².
template <typename S>
S kl_normal_grad_mu(S mu_p, S mu_q, S std_q) noexcept {
  return (mu_p - mu_q) / (std_q * std_q);
}

/// ∂KL/∂log σp = r - 1.
template <typename S>
S kl_normal_grad_log_std(S log_std_p, S std_q) noexcept {
  const S ratio = std::exp(log_std_p) / std_q;
  return ratio * ratio - S(1);
}

/// Scaled entropy -lp · (A · lp) / (lp + ε) from a log-probability lp (the ratio is not
/// detached).
template <typename S>
S scaled_entropy(S log_prob, int action_dim) noexcept {
  const S a = static_cast<S>(action_dim);
  return -log_prob * (a * log_prob) / (log_prob + static_cast<S>(entropy_ratio_epsilon));
}

/// \brief TD-MPC2's scaled entropy -lpc · (A · lpg) / (lpc + ε) from the corrected
/// log-probability lpc and the Gaussian one lpg (docs/recipes.md §3.2; nothing detached).
/// With lpc = lpg it is BMPC's scaled_entropy.
template <typename S>
S scaled_entropy(S log_prob_c, S log_prob_g, int action_dim) noexcept {
  const S a = static_cast<S>(action_dim);
  return -log_prob_c * (a * log_prob_g) / (log_prob_c + static_cast<S>(entropy_ratio_epsilon));
}

/// ∂ scaled_entropy(lpc, lpg) / ∂lpc = -A · lpg · ε / (lpc + ε)².
template <typename S>
S scaled_entropy_grad_c(S log_prob_c, S log_prob_g, int action_dim) noexcept {
  const S eps = static_cast<S>(entropy_ratio_epsilon);
  const S shifted = log_prob_c + eps;
  return -static_cast<S>(action_dim) * log_prob_g * eps / (shifted * shifted);
}

/// ∂ scaled_entropy(lpc, lpg) / ∂lpg = -A · lpc / (lpc + ε).
template <typename S>
S scaled_entropy_grad_g(S log_prob_c, int action_dim) noexcept {
  return -static_cast<S>(action_dim) * log_prob_c / (log_prob_c + static_cast<S>(entropy_ratio_epsilon));
}

/// ∂(scaled entropy)/∂ log σ_i = A · lp (lp + 2ε) / (lp + ε)², the same for every i,
/// since ∂lp/∂ log σ_i = -1.
template <typename S>
S scaled_entropy_grad_log_std(S log_prob, int action_dim) noexcept {
  const S a = static_cast<S>(action_dim);
  const S eps = static_cast<S>(entropy_ratio_epsilon);
  const S shifted = log_prob + eps;
  return a * log_prob * (log_prob + S(2) * eps) / (shifted * shifted);
}

}  // namespace bmpc
