#pragma once
/// \file
/// \brief What the two policy objectives share (docs/algorithm.md §4, docs/recipes.md
/// §3.4): the trace of one policy step, the policy's sample at every column with its
/// log-probabilities and scaled entropy, the ρ-weighted loss over steps, and the
/// backward from per-dimension gradients through the entropy and the log-σ squash into
/// the policy's parameters.

#include <Eigen/Core>
#include <array>
#include <cmath>
#include <cstddef>
#include <vector>

#include "bmpc/math/gaussian.hpp"
#include "bmpc/math/running_scale.hpp"
#include "bmpc/model/config.hpp"
#include "bmpc/model/model.hpp"
#include "bmpc/model/policy_head.hpp"
#include "bmpc/nn/tensor.hpp"

namespace bmpc::learn {

/// What one policy step computed (time-major columns).
/// \tparam A action size
/// \tparam S scalar type
template <int A, typename S>
struct PolicyTrace {
  /// \var pi_mean
  /// Policy mean tanh(μ_raw): action × steps · size.
  /// \var pi_log_std
  /// Policy log σ, squashed into the head's acting bounds.
  /// \var pi_std
  /// Policy σ.
  /// \var kl_per_dim
  /// KL(π ‖ expert) of each action dimension (imitation).
  /// \var pi_action
  /// The sampled action: clamp(tanh(μ_raw) + σ ε) for BMPC's head, tanh(u) for TD-MPC2's.
  /// \var pi_u
  /// μ_raw + σ ε, the pre-squash sample.
  /// \var pi_eps
  /// The step's standard-normal noise ε.
  nn::Batch<S, A> pi_mean, pi_log_std, pi_std, kl_per_dim, pi_action, pi_u, pi_eps;
  /// \var log_prob
  /// Gaussian log-density of the sample: 1 × steps · size.
  /// \var log_prob_c
  /// log_prob with TD-MPC2's tanh correction (equal to log_prob for BMPC's head).
  /// \var scaled_entropy
  /// Scaled entropy of the sample (see bmpc::scaled_entropy).
  /// \var kl
  /// KL(π ‖ expert) averaged over action dimensions (imitation).
  /// \var q
  /// The pair's average Q at (z_t, a_t) (max-Q).
  nn::Batch<S, 1> log_prob, log_prob_c, scaled_entropy, kl, q;
  /// Unweighted loss of each step: mean_b (KL / S - c · scaled_entropy), or
  /// mean_b -(c · scaled_entropy + Q / S) for max-Q.
  std::vector<S> policy_per_step;
  /// The running scale's last update (set when the step updates the scale).
  typename RunningScale<S>::Step scale_step{};
  /// The online members of a max-Q step.
  MemberPair pair{0, 1};
};

/// What a policy step keeps between its forward and backward, one per thread.
/// \tparam Net the policy network
template <typename Net, typename S>
struct PolicyData {
  typename Net::Tape tape;                       ///< the training forward
  nn::Batch<S, Net::out_dim> d_out;              ///< ∂loss/∂(μ_raw; s_raw)
  nn::Arena<S> grads;                            ///< the policy arena's gradient
};

/// Fills the sample part of `tr` from the policy's outputs `out` (μ_raw; s_raw) and the
/// noise `eps`: mean, log σ (the head's acting bounds), σ, u = μ_raw + σ ε, the action,
/// the log-probability with and without the tanh correction, and the scaled entropy.
template <int A, typename S, typename Out>
void sample_columns(const PolicyHead& head, const Out& out, const nn::Batch<S, A>& eps, PolicyTrace<A, S>& tr) {
  const nn::Index n = out.cols();
  tr.pi_eps = eps;
  tr.pi_mean.resize(A, n);
  tr.pi_log_std.resize(A, n);
  tr.pi_std.resize(A, n);
  tr.pi_action.resize(A, n);
  tr.pi_u.resize(A, n);
  tr.log_prob.resize(1, n);
  tr.log_prob_c.resize(1, n);
  tr.scaled_entropy.resize(1, n);
  for (nn::Index j = 0; j < n; ++j) {
    S lp = 0, correction = 0;
    for (int i = 0; i < A; ++i) {
      const S log_std = head.log_std.squash(out(A + i, j));
      const S sigma = std::exp(log_std);
      tr.pi_mean(i, j) = policy_head::mean(out(i, j));
      tr.pi_log_std(i, j) = log_std;
      tr.pi_std(i, j) = sigma;
      tr.pi_u(i, j) = out(i, j) + sigma * eps(i, j);
      tr.pi_action(i, j) = policy_head::action(head.kind, out(i, j), sigma, eps(i, j));
      if (head.kind == HeadKind::tdmpc2) correction += policy_head::tanh_correction(tr.pi_action(i, j));
      lp += policy_head::log_prob_term(eps(i, j), log_std);
    }
    tr.log_prob(0, j) = lp;
    tr.log_prob_c(0, j) = lp + correction;
    tr.scaled_entropy(0, j) =
        head.kind == HeadKind::bmpc ? scaled_entropy(lp, A) : scaled_entropy(lp + correction, lp, A);
  }
}

/// (1/steps) Σ_t ρ^t · mean_b column(j) over the columns of `tr` (steps · b), keeping
/// each step's mean in tr.policy_per_step.
template <int A, typename S, typename Column>
S weighted_steps(PolicyTrace<A, S>& tr, nn::Index b, double rho, Column column) {
  const int steps = static_cast<int>(tr.scaled_entropy.cols() / b);
  tr.policy_per_step.assign(static_cast<std::size_t>(steps), S(0));
  S loss = 0;
  double weight = 1.0;
  for (int t = 0; t < steps; ++t) {
    S sum = 0;
    for (nn::Index j = t * b; j < (t + 1) * b; ++j) sum += column(j);
    const S per_step = sum / static_cast<S>(b);
    tr.policy_per_step[static_cast<std::size_t>(t)] = per_step;
    loss += static_cast<S>(weight) * per_step;
    weight *= rho;
  }
  return loss / static_cast<S>(steps);
}

/// Adds the scaled entropy's gradient (weight `d_entropy`) to one action dimension's
/// ∂/∂μ_raw and ∂/∂log σ: for BMPC's head A · lp (lp + 2ε)/(lp + ε)² on log σ; for
/// TD-MPC2's the exact derivative of -lpc · A · lpg / (lpc + ε) through both
/// log-probabilities (docs/recipes.md §3.2).
template <int A, typename S>
void entropy_gradient(HeadKind kind, const PolicyTrace<A, S>& tr, nn::Index j, int i, S d_entropy, S& d_mu_raw,
                      S& d_log_std) noexcept {
  const S lpg = tr.log_prob(0, j);
  if (kind == HeadKind::bmpc) {
    d_log_std += d_entropy * scaled_entropy_grad_log_std(lpg, A);
    return;
  }
  const S lpc = tr.log_prob_c(0, j);
  const S dc = d_entropy * scaled_entropy_grad_c(lpc, lpg, A);
  const S dg = d_entropy * scaled_entropy_grad_g(lpc, A);
  const S sigma = tr.pi_std(i, j), eps = tr.pi_eps(i, j);
  const S c = policy_head::tanh_correction_derivative(tr.pi_action(i, j));  // ∂lpc/∂u_i
  // lpg: ∂/∂log σ_i = -1. lpc = lpg + Σ correction(tanh(u)): ∂/∂log σ_i = -1 + c σ ε, ∂/∂μ_raw_i = c.
  d_log_std += -dg + dc * (S(-1) + c * sigma * eps);
  d_mu_raw += dc * c;
}

/// The policy's backward: for every column the objective's own gradient on (μ_raw, log σ)
/// of each dimension, `own(t, i, j, d_mu_raw, d_log_std)` with t the column's step,
/// then the entropy's (weight -entropy_coef · ρ^t / (steps · b)) and the log-σ squash,
/// then the network into p.grads (zeroed first).
template <typename Net, int A, typename S, typename Own>
void policy_backward(const Net& net, const S* params, const PolicyHead& head, const PolicyTrace<A, S>& tr,
                     nn::Index b, double rho, double entropy_coef, PolicyData<Net, S>& p, Own own) {
  const auto& out = p.tape.output();
  const nn::Index n = out.cols();
  const int steps = static_cast<int>(n / b);
  p.d_out.resize(2 * A, n);
  double weight = 1.0;
  for (int t = 0; t < steps; ++t) {
    const S w = static_cast<S>(weight / (steps * b));
    const S d_entropy = -static_cast<S>(entropy_coef) * w;  // ∂loss/∂scaled_entropy
    for (nn::Index j = t * b; j < (t + 1) * b; ++j) {
      for (int i = 0; i < A; ++i) {
        S d_mu_raw = 0, d_log_std = 0;
        own(w, i, j, d_mu_raw, d_log_std);
        entropy_gradient(head.kind, tr, j, i, d_entropy, d_mu_raw, d_log_std);
        p.d_out(i, j) = d_mu_raw;
        p.d_out(A + i, j) = d_log_std * head.log_std.squash_derivative(out(A + i, j));
      }
    }
    weight *= rho;
  }
  p.grads.setZero();
  net.backward(params, p.tape, p.d_out, p.grads.data());
}

}  // namespace bmpc::learn
