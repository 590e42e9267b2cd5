#pragma once
/// \file
/// \brief The max-Q objective (docs/recipes.md §3.4): the policy maximises Q / S of one
/// pair of online members plus the scaled-entropy bonus. The gradient reaches the policy
/// through the action and the entropy only; nothing reaches the Q ensemble or the world
/// model.

#include "bmpc/learn/config.hpp"
#include "bmpc/learn/policy_sample.hpp"
#include "bmpc/model/model.hpp"

namespace bmpc::learn {

/// What a max-Q step's pair of Q members keeps between forward and backward, one per thread.
template <Dims D, typename S>
struct QPairData {
  static constexpr int input_dim = D.latent + D.action;  ///< rows of [z; a]
  using Value = typename Model<D, S>::Value;             ///< one Q member
  nn::Batch<S, input_dim> input;                     ///< [z_t; a_t]
  nn::Batch<S, input_dim> d_input;                   ///< ∂loss/∂[z_t; a_t] of the pair
  nn::Batch<S, input_dim> d_member;                  ///< of one member
  std::array<typename Value::Tape, 2> tapes;         ///< the pair's training forwards
  Eigen::Matrix<S, 2, Eigen::Dynamic> members;       ///< each member's decoded Q
  nn::Batch<S, D.num_bins> d_logits;                 ///< ∂loss/∂logits of a member
  nn::Arena<S> scratch_grads;                        ///< the detached members' discarded gradients
};

/// \brief Max-Q learning of policy k: forward, loss and backward over an inference model
/// with a Q ensemble, with the per-thread PolicyData, the Q scratch and PolicyTrace.
template <Dims D, typename S>
  requires(D.value == ValueInput::state_action)
struct MaxQ {
  using ModelType = Model<D, S>;                  ///< the model whose policy learns
  using Value = typename ModelType::Value;        ///< one Q member
  using Trace = PolicyTrace<D.action, S>;         ///< what a step computes
  using Data = PolicyData<typename ModelType::Policy, S>;  ///< what the policy keeps
  using Actions = nn::Batch<S, D.action>;         ///< action × columns
  static constexpr int input_dim = D.latent + D.action;  ///< rows of [z; a]

  using QData = QPairData<D, S>;                  ///< what the pair's Q keeps

  /// Policy k's sample at every column of `zs` (all H + 1 rollout latents) and the
  /// average Q of the online `pair` there, in training mode (`value_train`'s dropout)
  /// with the current parameters.
  static void forward(const ModelType& model, const Value& value_train, int k, nn::ConstBatchRef<S, D.latent> zs,
                      const Actions& eps, MemberPair pair, Trace& tr, Data& data, QData& q, Rng& rng) {
    const nn::Index n = zs.cols();
    const auto& out = model.policy_net().forward_train(model.policy_params(k).data(), zs, data.tape, rng);
    sample_columns(model.config().head(k), out, eps, tr);
    tr.pair = pair;
    q.input.resize(input_dim, n);
    q.input.topRows(D.latent) = zs;
    q.input.bottomRows(D.action) = tr.pi_action;
    tr.q.setZero(1, n);
    q.members.resize(2, n);
    for (int m = 0; m < 2; ++m) {
      const auto& logits = value_train.forward_train(model.value_params(tr.pair[m]), q.input, q.tapes[m], rng);
      model.two_hot().decode_batch(logits, q.members.row(m));
    }
    tr.q = S(0.5) * (q.members.row(0) + q.members.row(1));
  }

  /// The values the running scale learns from: Q, one per column.
  static const nn::Batch<S, 1>& scale_values(const Trace& tr) noexcept { return tr.q; }

  /// (1/steps) Σ_t ρ^t · mean_b −(entropy_coef · scaled_entropy_t + Q_t / scale).
  static S loss(const LearnerConfig& config, S scale, nn::Index b, Trace& tr) {
    const S entropy_coef = static_cast<S>(config.entropy_coef);
    return weighted_steps(tr, b, config.rho,
                          [&](nn::Index j) { return -(entropy_coef * tr.scaled_entropy(0, j) + tr.q(0, j) / scale); });
  }

  /// ∂loss/∂θ of policy k into data.grads, through ∂Q/∂a of the pair.
  static void backward(const ModelType& model, const Value& value_train, int k, const LearnerConfig& config, S scale,
                       nn::Index b, const Trace& tr, Data& data, QData& q) {
    const nn::Index n = data.tape.output().cols();
    const int steps = static_cast<int>(n / b);
    // ∂loss/∂Q_t of each column, halved for each member of the pair.
    q.d_logits.resize(D.num_bins, n);
    q.d_input.setZero(input_dim, n);
    q.scratch_grads.resize(Value::param_count);
    q.d_member.resize(input_dim, n);
    for (int m = 0; m < 2; ++m) {
      const auto& logits = q.tapes[m].output();
      double weight = 1.0;
      for (int t = 0; t < steps; ++t) {
        const S d_q = -static_cast<S>(weight / (steps * b)) / scale;
        for (nn::Index j = t * b; j < (t + 1) * b; ++j) {
          auto g = q.d_logits.col(j);
          model.two_hot().decode_gradient(logits.col(j), g);
          g *= S(0.5) * d_q;
        }
        weight *= config.rho;
      }
      q.scratch_grads.setZero();  // the detached view: parameter gradients are discarded
      value_train.backward(model.value_params(tr.pair[m]), q.tapes[m], q.d_logits, q.scratch_grads.data(), q.d_member);
      q.d_input += q.d_member;
    }
    const PolicyHead& head = model.config().head(k);
    auto own = [&](S, int i, nn::Index j, S& d_mu_raw, S& d_log_std) {
      const S da = q.d_input(D.latent + i, j);
      const S a = tr.pi_action(i, j), sigma = tr.pi_std(i, j), eps_i = tr.pi_eps(i, j);
      if (head.kind == HeadKind::tdmpc2) {
        const S du = da * (S(1) - a * a);  // a = tanh(u), u = μ_raw + σ ε
        d_mu_raw = du;
        d_log_std = du * sigma * eps_i;
      } else {
        const S mean = tr.pi_mean(i, j), pre = mean + sigma * eps_i;
        const S inside = pre >= S(-1) && pre <= S(1) ? S(1) : S(0);  // the clamp's gradient
        d_mu_raw = da * inside * policy_head::mean_derivative(mean);
        d_log_std = da * inside * sigma * eps_i;
      }
    };
    policy_backward(model.policy_net(), model.policy_params(k).data(), head, tr, b, config.rho, config.entropy_coef,
                    data, own);
  }
};

}  // namespace bmpc::learn
