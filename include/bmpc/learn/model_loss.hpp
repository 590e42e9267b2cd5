#pragma once
/// \file
/// \brief The model loss (docs/algorithm.md §3.2, §8): the latent rollout from z_0 =
/// encoder(o_0) through the dynamics, and the ρ-weighted consistency, reward and value
/// losses (training mode: value dropout active), with the termination loss of an
/// episodic model; and its gradient into the model arena.

#include <Eigen/Core>
#include <algorithm>
#include <array>
#include <cmath>
#include <cstddef>
#include <vector>

#include "bmpc/learn/config.hpp"
#include "bmpc/learn/model_arena.hpp"
#include "bmpc/model/model.hpp"
#include "bmpc/model/training_batch.hpp"

namespace bmpc::learn {

/// \brief The model loss over an inference model, with its per-thread Data and Trace.
template <Dims D, typename S>
struct ModelLoss {
  using ModelType = Model<D, S>;                       ///< the model that learns
  using Value = typename ModelType::Value;             ///< one value member
  static constexpr bool q_value = ModelType::q_value;  ///< Q(z, a) members read [z_t, a_t]
  static constexpr int za_dim = ModelType::za_dim;     ///< rows of [z; a]
  static constexpr int value_input_dim = ModelType::value_input_dim;  ///< rows of a member's input
  template <int Rows>
  using Batch = nn::Batch<S, Rows>;                    ///< features × columns

  /// What the loss computed (time-major columns).
  struct Trace {
    Batch<D.latent> zs;                   ///< z_0 = encoder(o_0), z_{t+1} = dynamics(z_t, a_t)
    Batch<za_dim> za;                     ///< [z_t, a_t], t < H
    std::vector<S> consistency_per_step;  ///< unweighted latent MSE of each step t < H
    Batch<1> reward_ce;                   ///< reward cross-entropy against r_t: 1 × H · size
    Eigen::Matrix<S, D.num_q, Eigen::Dynamic> value_ce;  ///< value cross-entropy of each member against y_t
    Batch<1> termination_logits;          ///< the termination head at z_{t+1} (episodic)
  };

  /// The training forwards of every network.
  struct Tapes {
    typename ModelType::Encoder::Tape encoder;                ///< at o_0
    std::vector<typename ModelType::Dynamics::Tape> dynamics;  ///< one per step
    typename ModelType::Reward::Tape reward;                  ///< at every [z_t, a_t]
    std::array<typename Value::Tape, D.num_q> value;          ///< each member at every z_t (or [z_t, a_t])
    typename ModelType::Termination::Tape termination;        ///< at every z_{t+1} (episodic)
  };

  /// What the loss keeps between forward and backward, one per thread.
  struct Data {
    Tapes tapes;                                         ///< the training forwards
    Batch<D.num_bins> d_reward_logits;                   ///< ∂/∂ reward logits (unweighted after forward)
    std::array<Batch<D.num_bins>, D.num_q> d_value_logits;  ///< ∂/∂ each member's logits
    Batch<D.latent> dz;                                  ///< ∂/∂z_t
    Batch<D.latent> dz_termination;                      ///< ∂/∂z_{t+1} through the termination head
    Batch<value_input_dim> dz_value;                     ///< ∂/∂ a member's input
    Batch<za_dim> dza;                                   ///< ∂/∂[z_t, a_t] through the reward net
    Batch<za_dim> dza_step;                              ///< ∂/∂[z_t, a_t] of one step through the dynamics
    Batch<1> d_termination;                              ///< ∂/∂ termination logits
  };

  /// The losses against the targets `td_targets` and encodings `true_zs` of the value
  /// target; `value_train` is the value net with its training dropout.
  static ModelLosses<S> forward(const ModelType& model, const Value& value_train, const LearnerConfig& config,
                                const TrainingBatch<D, S>& batch, const Batch<D.latent>& true_zs,
                                const Batch<1>& td_targets, Trace& tr, Data& data, Rng& rng) {
    const int h = batch.horizon;
    const nn::Index b = batch.size;
    const nn::Index n = nn::Index{h} * b;
    Tapes& tapes = data.tapes;
    const ModelArena<D, const S> params(model.model_params());
    tr.zs.resize(D.latent, (h + 1) * b);
    tr.za.resize(za_dim, n);
    tapes.dynamics.resize(static_cast<std::size_t>(h));
    tr.zs.leftCols(b) = model.encoder().forward_train(params.encoder(), batch.obs.leftCols(b), tapes.encoder, rng);
    for (int t = 0; t < h; ++t) {
      tr.za.middleCols(t * b, b).topRows(D.latent) = tr.zs.middleCols(t * b, b);
      tr.za.middleCols(t * b, b).bottomRows(D.action) = batch.action.middleCols(t * b, b);
      tr.zs.middleCols((t + 1) * b, b) = model.dynamics().forward_train(
          params.dynamics(), tr.za.middleCols(t * b, b), tapes.dynamics[static_cast<std::size_t>(t)], rng);
    }
    const auto& reward_logits = model.reward_net().forward_train(params.reward(), tr.za, tapes.reward, rng);
    for (int q = 0; q < D.num_q; ++q) {
      if constexpr (q_value) {
        value_train.forward_train(params.value(q), tr.za, tapes.value[q], rng);
      } else {
        value_train.forward_train(params.value(q), tr.zs.leftCols(n), tapes.value[q], rng);
      }
    }

    const TwoHot<D.num_bins>& two_hot = model.two_hot();
    ModelLosses<S> losses;
    tr.consistency_per_step.assign(static_cast<std::size_t>(h), S(0));
    tr.reward_ce.resize(1, n);
    tr.value_ce.resize(D.num_q, n);
    data.d_reward_logits.resize(D.num_bins, n);
    for (int q = 0; q < D.num_q; ++q) data.d_value_logits[q].resize(D.num_bins, n);
    double weight = 1.0;
    for (int t = 0; t < h; ++t) {
      const S consistency = (tr.zs.middleCols((t + 1) * b, b) - true_zs.middleCols((t + 1) * b, b)).squaredNorm() /
                            static_cast<S>(D.latent * b);
      tr.consistency_per_step[static_cast<std::size_t>(t)] = consistency;
      S reward_sum = 0, value_sum = 0;
      for (nn::Index j = t * b; j < (t + 1) * b; ++j) {
        auto grad = data.d_reward_logits.col(j);
        tr.reward_ce(0, j) = two_hot.cross_entropy(reward_logits.col(j), batch.reward(0, j), &grad);
        reward_sum += tr.reward_ce(0, j);
        for (int q = 0; q < D.num_q; ++q) {
          auto vgrad = data.d_value_logits[q].col(j);
          tr.value_ce(q, j) = two_hot.cross_entropy(tapes.value[q].output().col(j), td_targets(0, j), &vgrad);
          value_sum += tr.value_ce(q, j);
        }
      }
      const S w = static_cast<S>(weight);
      losses.consistency += w * consistency;
      losses.reward += w * reward_sum / static_cast<S>(b);
      losses.value += w * value_sum / static_cast<S>(b * D.num_q);
      weight *= config.rho;
    }
    losses.consistency /= static_cast<S>(h);
    losses.reward /= static_cast<S>(h);
    losses.value /= static_cast<S>(h);
    losses.total = static_cast<S>(config.consistency_coef) * losses.consistency +
                   static_cast<S>(config.reward_coef) * losses.reward +
                   static_cast<S>(config.value_coef) * losses.value;
    if (model.config().episodic) {
      // Binary cross-entropy with logits of the head at z_1..z_H against d_0..d_{H-1},
      // averaged over H · B, no ρ weights (docs/algorithm.md §8).
      tr.termination_logits = model.termination_net().forward_train(model.termination_params().data(),
                                                                    tr.zs.middleCols(b, n), tapes.termination, rng);
      data.d_termination.resize(1, n);
      S sum = 0;
      for (nn::Index j = 0; j < n; ++j) {
        const S x = tr.termination_logits(0, j), d = batch.terminated(0, j);
        sum += std::max(x, S(0)) - x * d + std::log1p(std::exp(-std::abs(x)));
        data.d_termination(0, j) = S(1) / (S(1) + std::exp(-x)) - d;
      }
      losses.termination = sum / static_cast<S>(n);
      losses.total += static_cast<S>(config.termination_coef) * losses.termination;
    }
    return losses;
  }

  /// ∂total/∂θ of the last forward into `grads` (the model arena's layout) and
  /// `termination_grads`, both zeroed first; `true_zs` as given to forward.
  static void backward(const ModelType& model, const Value& value_train, const LearnerConfig& config,
                       const TrainingBatch<D, S>& batch, const Batch<D.latent>& true_zs, const Trace& tr, Data& data,
                       nn::Arena<S>& grads, nn::Arena<S>& termination_grads) {
    const int h = batch.horizon;
    const nn::Index b = batch.size;
    const nn::Index n = nn::Index{h} * b;
    Tapes& tapes = data.tapes;
    const ModelArena<D, const S> params(model.model_params());
    const ModelArena<D, S> g(grads);
    grads.setZero();
    termination_grads.setZero();
    data.dz.setZero(D.latent, (h + 1) * b);
    data.dza.resize(za_dim, n);

    // Per-column weights ρ^t · coef / (H · B [· num_q]) of the cross-entropy gradients.
    double weight = 1.0;
    for (int t = 0; t < h; ++t) {
      const S wr = static_cast<S>(config.reward_coef * weight / (h * b));
      const S wv = static_cast<S>(config.value_coef * weight / (h * b * D.num_q));
      data.d_reward_logits.middleCols(t * b, b) *= wr;
      for (int q = 0; q < D.num_q; ++q) data.d_value_logits[q].middleCols(t * b, b) *= wv;
      const S wc = static_cast<S>(config.consistency_coef * weight * 2.0 / (h * b * D.latent));
      data.dz.middleCols((t + 1) * b, b) += wc * (tr.zs.middleCols((t + 1) * b, b) - true_zs.middleCols((t + 1) * b, b));
      weight *= config.rho;
    }
    model.reward_net().backward(params.reward(), tapes.reward, data.d_reward_logits, g.reward(), data.dza);
    data.dz.leftCols(n) += data.dza.topRows(D.latent);
    data.dz_value.resize(value_input_dim, n);
    for (int q = 0; q < D.num_q; ++q) {
      value_train.backward(params.value(q), tapes.value[q], data.d_value_logits[q], g.value(q), data.dz_value);
      data.dz.leftCols(n) += data.dz_value.topRows(D.latent);  // the buffer actions of [z, a] are data
    }
    if (model.config().episodic) {
      data.d_termination *= static_cast<S>(config.termination_coef / static_cast<double>(n));
      data.dz_termination.resize(D.latent, n);
      model.termination_net().backward(model.termination_params().data(), tapes.termination, data.d_termination,
                                       termination_grads.data(), data.dz_termination);
      data.dz.middleCols(b, n) += data.dz_termination;
    }
    data.dza_step.resize(za_dim, b);
    for (int t = h - 1; t >= 0; --t) {
      model.dynamics().backward(params.dynamics(), tapes.dynamics[static_cast<std::size_t>(t)],
                                data.dz.middleCols((t + 1) * b, b), g.dynamics(), data.dza_step);
      data.dz.middleCols(t * b, b) += data.dza_step.topRows(D.latent);
    }
    model.encoder().backward(params.encoder(), tapes.encoder, data.dz.leftCols(b), g.encoder());
  }
};

}  // namespace bmpc::learn
