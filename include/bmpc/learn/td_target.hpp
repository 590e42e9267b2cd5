#pragma once
/// \file
/// \brief The value target y_t, without gradient (docs/algorithm.md §3.1, docs/recipes.md
/// §3.3): model-based for a V ensemble (3b), Q-iteration for a Q ensemble (3a, with the
/// min or the average of one pair of target members).

#include <Eigen/Core>
#include <array>

#include "bmpc/learn/config.hpp"
#include "bmpc/model/model.hpp"
#include "bmpc/model/training_batch.hpp"

namespace bmpc::learn {

/// \brief The value target over an inference model and the target ensemble's parameters.
template <Dims D, typename S>
struct TdTarget {
  using ModelType = Model<D, S>;                 ///< the model the target reads
  static constexpr bool q_value = ModelType::q_value;  ///< Q-iteration, else model-based
  template <int Rows>
  using Batch = nn::Batch<S, Rows>;              ///< features × columns

  /// What the target computed (time-major columns). With td_horizon N > 1, the policy
  /// and reward-logit entries hold the first imagined step, td_reward and td_next_z the
  /// last one.
  struct Trace {
    Batch<D.latent> true_zs;         ///< ẑ_0..ẑ_H = encoder(o_t)
    Batch<D.action> td_policy_mean;  ///< tanh(μ_raw) at ẑ_t (ẑ_{t+1} for Q-iteration)
    Batch<D.action> td_policy_std;   ///< σ there, log σ squashed into policy A's acting bounds
    Batch<D.action> td_action;       ///< the policy sample there
    Batch<D.num_bins> td_reward_logits;  ///< reward logits at (ẑ_t, a) of the first imagined step (model-based)
    Batch<1> td_reward;              ///< decoded r̂(ẑ_t, a) (model-based), or the observed r_t
    Batch<D.latent> td_next_z;       ///< dynamics(ẑ_t, a) (model-based)
    Batch<1> td_alive;               ///< 1 − the termination mask at the bootstrap (episodic), else 1
    std::array<Batch<D.num_bins>, D.num_q> td_target_logits;      ///< each target member's logits
    Eigen::Matrix<S, D.num_q, Eigen::Dynamic> td_target_members;  ///< each target member's value
    Batch<1> td_target_value;        ///< the pair of target members, reduced
    MemberPair td_pair{0, 1};        ///< that pair
    Batch<1> td_targets;             ///< y_t
  };

  /// The imagined rollout of the model-based target, one per thread.
  struct Data {
    Batch<D.action> rollout_a;  ///< the policy's actions of an imagined step
    Batch<D.latent> rollout_z;  ///< its latents
    Batch<1> done;              ///< the predicted termination there (episodic)
  };

  /// Imagined steps of the target: config.td_horizon (model-based), 1 for Q-iteration.
  static int steps(const LearnerConfig& config) noexcept { return q_value ? 1 : config.td_horizon; }

  /// y_t for t < H into tr.td_targets, and ẑ_t = encoder(o_t) into tr.true_zs, with the
  /// target ensemble `target` (num_q value blocks) and one `pair` of its members for all
  /// columns. Model-based: y_t = Σ_{k<N} γ^k r̂_k + γ^N · mean(V̄_i, V̄_j)(z_N) along an
  /// imagined rollout from ẑ_t through policy A; Q-iteration: y_t = r_t + γ (1 − d_t) ·
  /// reduce(Q̄_i, Q̄_j)(ẑ_{t+1}, a′), a′ policy A's sample at ẑ_{t+1}. `eps` holds the
  /// policy noise of every imagined step, step k in columns [k · n, (k + 1) · n).
  static void forward(const ModelType& model, const S* target, const LearnerConfig& config,
                      const TrainingBatch<D, S>& batch, const Batch<D.action>& eps, MemberPair pair, Trace& tr,
                      Data& data, typename ModelType::Workspace& ws) {
    const nn::Index b = batch.size;
    const nn::Index n = nn::Index{batch.horizon} * b;
    tr.true_zs.resize(D.latent, (batch.horizon + 1) * b);
    model.encode(batch.obs, tr.true_zs, ws);

    const PolicyHead& head = model.config().policy;
    tr.td_policy_mean.resize(D.action, n);
    tr.td_policy_std.resize(D.action, n);
    tr.td_action.resize(D.action, n);
    tr.td_reward.resize(1, n);
    tr.td_alive.setOnes(1, n);
    tr.td_target_value.resize(1, n);
    tr.td_target_members.resize(D.num_q, n);
    for (auto& logits : tr.td_target_logits) logits.resize(D.num_bins, n);
    nn::BatchRef<S, D.action> mean_ref(tr.td_policy_mean), std_ref(tr.td_policy_std);
    const S gamma = static_cast<S>(model.discount());
    tr.td_pair = pair;

    if constexpr (q_value) {
      // Q-iteration (3a): bootstrap from the next observation's encoding and the observed reward.
      const auto z_next = tr.true_zs.middleCols(b, n);
      model.sample_policy(z_next, eps.leftCols(n), head.kind, head.log_std, tr.td_action, ws, &mean_ref, &std_ref, 0);
      const Reduce reduce = config.value_target == ValueTarget::q_min ? Reduce::minimum : Reduce::average;
      model.ensemble_value(target, model.concat(z_next, tr.td_action, ws), tr.td_target_value, ws, tr.td_pair, reduce,
                           &tr.td_target_logits, &tr.td_target_members);
      tr.td_reward = batch.reward;
      if (model.config().episodic) tr.td_alive = (S(1) - batch.terminated.array()).matrix();
      tr.td_targets = (tr.td_reward.array() + gamma * tr.td_alive.array() * tr.td_target_value.array()).matrix();
    } else {
      // Model-based (3b): an imagined rollout through policy A, the learned reward and dynamics.
      tr.td_next_z.resize(D.latent, n);
      tr.td_targets.setZero(1, n);
      data.rollout_z = tr.true_zs.leftCols(n);
      data.rollout_a.resize(D.action, n);
      data.done.resize(1, n);
      double discount = 1.0;
      for (int k = 0; k < config.td_horizon; ++k) {
        model.sample_policy(data.rollout_z, eps.middleCols(k * n, n), head.kind, head.log_std, data.rollout_a, ws,
                            k == 0 ? &mean_ref : nullptr, k == 0 ? &std_ref : nullptr, 0);
        model.reward(data.rollout_z, data.rollout_a, tr.td_reward, ws);
        if (k == 0) {
          tr.td_action = data.rollout_a;
          tr.td_reward_logits = ws.logits.leftCols(n);
        }
        if (model.config().episodic) tr.td_reward.array() *= tr.td_alive.array();
        tr.td_targets += static_cast<S>(discount) * tr.td_reward;
        model.next(data.rollout_z, data.rollout_a, tr.td_next_z, ws);
        data.rollout_z = tr.td_next_z;
        if (model.config().episodic) {
          // After a predicted termination of the imagined transition nothing more counts.
          model.termination(data.rollout_z, data.done, ws);
          tr.td_alive.array() *= S(1) - data.done.array();
        }
        discount *= model.discount();
      }
      model.ensemble_value(target, data.rollout_z, tr.td_target_value, ws, tr.td_pair, Reduce::average,
                           &tr.td_target_logits, &tr.td_target_members);
      if (model.config().episodic) tr.td_target_value.array() *= tr.td_alive.array();
      tr.td_targets += static_cast<S>(discount) * tr.td_target_value;
    }
  }
};

}  // namespace bmpc::learn
