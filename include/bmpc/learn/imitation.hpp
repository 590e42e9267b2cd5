#pragma once
/// \file
/// \brief The imitation objective (docs/algorithm.md §4): the policy matches the
/// planner's expert distribution, KL(π ‖ expert) against the running scale, with the
/// scaled-entropy bonus, on the detached rollout latents.

#include "bmpc/learn/config.hpp"
#include "bmpc/learn/policy_sample.hpp"
#include "bmpc/model/model.hpp"

namespace bmpc::learn {

/// \brief Imitation of the planner by policy k: forward, loss and backward over an
/// inference model, with the per-thread PolicyData and PolicyTrace.
template <Dims D, typename S>
struct Imitation {
  using ModelType = Model<D, S>;                  ///< the model whose policy learns
  using Trace = PolicyTrace<D.action, S>;         ///< what a step computes
  using Data = PolicyData<typename ModelType::Policy, S>;  ///< what it keeps
  using Actions = nn::Batch<S, D.action>;         ///< action × columns

  /// A missing expert entry (NaN) reads as N(0, 1).
  static S expert_mu(S m) noexcept { return std::isnan(m) ? S(0) : m; }
  /// A missing expert entry (NaN) reads as N(0, 1).
  static S expert_sigma(S s) noexcept { return std::isnan(s) ? S(1) : s; }

  /// Policy k's outputs, sample and KL to the expert at every column of `zs`.
  static void forward(const ModelType& model, int k, nn::ConstBatchRef<S, D.latent> zs, const Actions& expert_mean,
                      const Actions& expert_std, const Actions& eps, Trace& tr, Data& data, Rng& rng) {
    const PolicyHead& head = model.config().head(k);
    const auto& out = model.policy_net().forward_train(model.policy_params(k).data(), zs, data.tape, rng);
    sample_columns(head, out, eps, tr);
    const nn::Index n = zs.cols();
    tr.kl_per_dim.resize(D.action, n);
    tr.kl.resize(1, n);
    for (nn::Index j = 0; j < n; ++j) {
      S kl = 0;
      for (int i = 0; i < D.action; ++i) {
        const S d = kl_normal(tr.pi_mean(i, j), tr.pi_log_std(i, j), expert_mu(expert_mean(i, j)),
                              expert_sigma(expert_std(i, j)));
        tr.kl_per_dim(i, j) = d;
        kl += d;
      }
      tr.kl(0, j) = kl / static_cast<S>(D.action);
    }
  }

  /// The values the running scale learns from: KL, one per column.
  static const nn::Batch<S, 1>& scale_values(const Trace& tr) noexcept { return tr.kl; }

  /// mean_t ρ^t · mean_b (KL_t / scale − entropy_coef · scaled_entropy_t).
  static S loss(const LearnerConfig& config, S scale, nn::Index b, Trace& tr) {
    const S entropy_coef = static_cast<S>(config.entropy_coef);
    return weighted_steps(tr, b, config.rho,
                          [&](nn::Index j) { return tr.kl(0, j) / scale - entropy_coef * tr.scaled_entropy(0, j); });
  }

  /// ∂loss/∂θ of policy k into data.grads.
  static void backward(const ModelType& model, int k, const LearnerConfig& config, S scale, nn::Index b,
                       const Actions& expert_mean, const Actions& expert_std, const Trace& tr, Data& data) {
    auto own = [&](S w, int i, nn::Index j, S& d_mu_raw, S& d_log_std) {
      const S d_kl = w / (static_cast<S>(D.action) * scale);  // ∂loss/∂KL_i
      const S mu = tr.pi_mean(i, j);
      const S sigma_e = expert_sigma(expert_std(i, j));
      const S d_mu = d_kl * kl_normal_grad_mu(mu, expert_mu(expert_mean(i, j)), sigma_e);
      d_mu_raw = d_mu * policy_head::mean_derivative(mu);
      d_log_std = d_kl * kl_normal_grad_log_std(tr.pi_log_std(i, j), sigma_e);
    };
    policy_backward(model.policy_net(), model.policy_params(k).data(), model.config().head(k), tr, b, config.rho,
                    config.entropy_coef, data, own);
  }
};

}  // namespace bmpc::learn
