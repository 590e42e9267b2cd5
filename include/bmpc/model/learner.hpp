#pragma once
/// \file
/// \brief `Learner<D, S>`: what trains an inference Model (docs/algorithm.md §3, §4):
/// gradients, the Adam states, the Polyak target of the value ensemble, the running
/// scale, the learner's random stream, the tapes and trace of the last update, and
/// the update steps, each public so that tests can compare every intermediate.

#include <Eigen/Core>
#include <array>
#include <cmath>
#include <cstdint>
#include <string>
#include <vector>

#include "bmpc/error.hpp"
#include "bmpc/io/state.hpp"
#include "bmpc/math/gaussian.hpp"
#include "bmpc/math/random.hpp"
#include "bmpc/math/running_scale.hpp"
#include "bmpc/model/config.hpp"
#include "bmpc/model/model.hpp"
#include "bmpc/model/policy_head.hpp"
#include "bmpc/model/training_batch.hpp"
#include "bmpc/nn/optim.hpp"

namespace bmpc {

/// Fixed policy noise for one update (tests and reference comparisons): `td` is the
/// TD target's ε, `policy` the policy step's (action × H · size each); null entries are
/// drawn from the learner's generator.
template <int ActionDim, typename S>
struct UpdateNoise {
  const nn::Batch<S, ActionDim>* td = nullptr;      ///< ε of the TD target's policy sample
  const nn::Batch<S, ActionDim>* policy = nullptr;  ///< ε of the policy step's log-probability
};

/// \brief Trains a Model: owns it, its gradients and optimiser states, the target
/// value ensemble and the running scale.
///
/// The model arena's gradient shares its layout (encoder | dynamics | reward | values),
/// so the gradient norm, the clip and the two Adam groups (encoder at lr × 0.3, the
/// rest at lr) are flat operations on segments (docs/design.md).
/// \tparam D the sizes
/// \tparam S scalar type (float; double for the reference and gradient tests)
template <Dims D, typename S = float>
class Learner {
 public:
  using ModelType = Model<D, S>;                        ///< the inference model trained
  using Scalar = S;                                     ///< the scalar type
  using Index = nn::Index;                              ///< sizes and column indices
  using Encoder = typename ModelType::Encoder;          ///< obs → latent
  using Dynamics = typename ModelType::Dynamics;        ///< [z, a] → next latent
  using Reward = typename ModelType::Reward;            ///< [z, a] → reward logits
  using Value = typename ModelType::Value;              ///< z → value logits
  using Policy = typename ModelType::Policy;            ///< z → (μ_raw, s_raw)
  using Workspace = typename ModelType::Workspace;      ///< inference scratch
  using Noise = UpdateNoise<D.action, S>;               ///< fixed update noise
  /// A batch of `Rows` features × samples.
  template <int Rows>
  using Batch = nn::Batch<S, Rows>;
  /// A read-only view of a batch.
  template <int Rows>
  using ConstRef = nn::ConstBatchRef<S, Rows>;

  static constexpr int action_dim = D.action;   ///< action size
  static constexpr int latent_dim = D.latent;   ///< latent size
  static constexpr int num_q = D.num_q;         ///< value-ensemble size
  static constexpr int num_bins = D.num_bins;   ///< two-hot support points
  static constexpr int za_dim = ModelType::za_dim;  ///< rows of [z; a]
  static constexpr Index model_param_count = ModelType::model_param_count;    ///< scalars of the model arena
  static constexpr Index policy_param_count = ModelType::policy_param_count;  ///< scalars of the policy arena

  /// Everything one update computed, kept for inspection (time-major columns).
  struct Trace {
    // TD target (no gradient). With td_horizon N > 1, the policy and reward-logit
    // entries hold the first imagined step, td_reward and td_next_z the last one.
    Batch<latent_dim> true_zs;         ///< ẑ_0..ẑ_H = encoder(o_t)
    Batch<action_dim> td_policy_mean;  ///< tanh(μ_raw) at ẑ_t, t < H
    Batch<action_dim> td_policy_std;   ///< σ at ẑ_t, log σ squashed into the acting bounds
    Batch<action_dim> td_action;       ///< clamp(μ + σ ε, -1, 1)
    Batch<num_bins> td_reward_logits;  ///< reward logits at (ẑ_t, a) of the first imagined step
    Batch<1> td_reward;                ///< decoded r̂(ẑ_t, a)
    Batch<latent_dim> td_next_z;       ///< dynamics(ẑ_t, a)
    std::array<Batch<num_bins>, num_q> td_target_logits;        ///< each target member's logits at z_N
    Eigen::Matrix<S, num_q, Eigen::Dynamic> td_target_members;  ///< each target member's value at z_N
    Batch<1> td_target_value;          ///< mean of the target members used
    Batch<1> td_targets;               ///< y_t
    // Model step.
    Batch<latent_dim> zs;              ///< z_0 = encoder(o_0), z_{t+1} = dynamics(z_t, a_t)
    Batch<za_dim> za;                  ///< [z_t, a_t], t < H
    std::vector<S> consistency_per_step;  ///< unweighted latent MSE of each step t < H
    Batch<1> reward_ce;                ///< reward cross-entropy against r_t: 1 × H · size
    Eigen::Matrix<S, num_q, Eigen::Dynamic> value_ce;  ///< value cross-entropy of each member against y_t
    // Policy step.
    /// \var pi_mean
    /// Policy mean tanh(μ_raw): action × H · size.
    /// \var pi_log_std
    /// Policy log σ, squashed into the acting bounds.
    /// \var pi_std
    /// Policy σ.
    /// \var kl_per_dim
    /// KL(π ‖ expert) of each action dimension.
    Batch<action_dim> pi_mean, pi_log_std, pi_std, kl_per_dim;
    /// \var log_prob
    /// Gaussian log-density of the sample μ + σ ε: 1 × H · size.
    /// \var scaled_entropy
    /// Scaled entropy of log_prob (see bmpc::scaled_entropy).
    /// \var kl
    /// KL(π ‖ expert) averaged over action dimensions.
    Batch<1> log_prob, scaled_entropy, kl;
    /// Unweighted policy loss of each step t < H: mean_b (KL / S - entropy_coef · scaled_entropy).
    std::vector<S> policy_per_step;
    /// The running scale's last update (set when policy_forward updates the scale).
    typename RunningScale<S>::Step scale_step{};
  };

  /// Validates both configurations (throws ConfigError), allocates every arena and
  /// initialises the model from a generator seeded with `seed`, which the learner
  /// then keeps (dropout, update noise).
  Learner(const ModelConfig& model_config, const LearnerConfig& config, std::uint64_t seed)
      : config_((config.validate(), config)),
        model_(model_config),
        scale_(typename RunningScale<S>::Options{.tau = config.scale_tau}),
        rng_(seed),
        grads_(nn::Arena<S>::Zero(model_param_count)),
        policy_grads_(nn::Arena<S>::Zero(policy_param_count)),
        target_value_(nn::Arena<S>::Zero(ModelType::value_param_count)),
        encoder_adam_(Encoder::param_count),
        rest_adam_(model_param_count - Encoder::param_count),
        policy_adam_(policy_param_count) {
    value_train_.template layer<0>().set_dropout(config_.value_dropout);
    initialize();
  }

  /// Re-initialises every model parameter (docs/algorithm.md §1.4) and resets the
  /// target, the optimisers and the running scale.
  void initialize() {
    model_.initialize(rng_, config_.value_init);
    target_value_ = model_.model_params().segment(ModelType::value_offset, ModelType::value_param_count);
    encoder_adam_.reset();
    rest_adam_.reset();
    policy_adam_.reset();
    scale_.set_value(static_cast<S>(scale_.options().initial));
  }

  /// The model trained.
  ModelType& model() noexcept { return model_; }
  /// The model trained.
  const ModelType& model() const noexcept { return model_; }
  /// The validated configuration.
  const LearnerConfig& config() const noexcept { return config_; }
  /// The learner's generator (initialisation, dropout, default update noise).
  Rng& rng() noexcept { return rng_; }
  /// What the last update computed.
  const Trace& trace() const noexcept { return trace_; }
  /// Reward logits of the last model_forward at (z_t, a_t), t < H.
  const Batch<num_bins>& reward_logits() const noexcept { return tapes_.reward.output(); }
  /// Value logits of member q in the last model_forward at z_t, t < H.
  const Batch<num_bins>& value_logits(int q) const noexcept { return tapes_.value[q].output(); }
  /// Policy outputs (μ_raw; s_raw) of the last policy_forward.
  const Batch<2 * D.action>& policy_outputs() const noexcept { return tapes_.policy.output(); }
  /// The running scale S of the policy's KL term.
  RunningScale<S>& scale() noexcept { return scale_; }
  /// The running scale S of the policy's KL term.
  const RunningScale<S>& scale() const noexcept { return scale_; }

  /// Gradients of the model arena, same layout.
  nn::Arena<S>& model_grads() noexcept { return grads_; }
  /// Gradients of the policy arena.
  nn::Arena<S>& policy_grads() noexcept { return policy_grads_; }
  /// The Polyak target of the value ensemble: num_q value blocks.
  nn::Arena<S>& target_value_params() noexcept { return target_value_; }
  /// The Polyak target of the value ensemble: num_q value blocks.
  const nn::Arena<S>& target_value_params() const noexcept { return target_value_; }
  /// Parameters of target member `q` (0 ≤ q < num_q).
  const S* target_params(int q) const noexcept { return target_value_.data() + q * Value::param_count; }
  /// Adam state of the encoder parameters (lr × enc_lr_scale).
  nn::AdamState<S>& encoder_adam() noexcept { return encoder_adam_; }
  /// Adam state of the rest of the model arena (dynamics, reward, values).
  nn::AdamState<S>& rest_adam() noexcept { return rest_adam_; }
  /// Adam state of the policy.
  nn::AdamState<S>& policy_adam() noexcept { return policy_adam_; }

  /// The learner's own state (docs/design.md, "State"): target, optimiser states,
  /// running scale and generator. The model's is visited through model().
  template <typename V>
  void visit_state(V&& v) {
    visit_state_of(*this, v);
  }
  /// The learner's own state, read only.
  template <typename V>
  void visit_state(V&& v) const {
    visit_state_of(*this, v);
  }

  /// Visits every parameter tensor with its gradient: f(name, info, param, grad), names
  /// as Model::for_each_tensor, then "target_value.q0.…" (grad nullptr).
  template <typename F>
  void for_each_tensor(F&& f) {
    S* const params = model_.model_params().data();
    model_.for_each_tensor([&](const std::string& name, const nn::TensorInfo& t, S* p) {
      S* g = p >= params && p < params + model_param_count ? grads_.data() + (p - params)
                                                           : policy_grads_.data() + (p - model_.policy_params().data());
      f(name, t, p, g);
    });
    for (int q = 0; q < num_q; ++q) {
      Value::for_each_tensor([&](const nn::TensorInfo& t) {
        f("target_value.q" + std::to_string(q) + "." + t.name, t,
          target_value_.data() + q * Value::param_count + t.offset, static_cast<S*>(nullptr));
      });
    }
  }

  /// Mean decoded value of the target ensemble (two members drawn with `rng` when num_q > 2).
  void target_value(ConstRef<latent_dim> z, nn::BatchRef<S, 1> v, Workspace& ws, Rng& rng) const noexcept {
    model_.ensemble_value(target_value_.data(), z, v, ws, rng);
  }

  // ---------------------------------------------------------------- update

  /// The full update on one batch (docs/algorithm.md §3.4): TD targets, model loss,
  /// clip and Adam step; in the training phase the policy imitation step on the rollout
  /// latents; then Polyak averaging of the target. `noise` may fix the policy noise. A
  /// non-finite model loss or gradient skips the whole update and changes nothing; a
  /// non-finite policy loss skips the policy step.
  UpdateInfo<S> update(const TrainingBatch<D, S>& batch, UpdatePhase phase = UpdatePhase::training,
                       Noise noise = {}) {
    check_batch(batch);
    const Index n = Index{batch.horizon} * batch.size;
    UpdateInfo<S> info;
    compute_td_targets(batch, noise.td != nullptr ? *noise.td : draw_noise(n));
    info.model = model_forward(batch);
    model_backward(batch);
    const S norm = nn::global_norm<S>({grads_});
    info.model_grad_norm = norm;
    if (!std::isfinite(info.model.total) || !std::isfinite(norm)) {
      info.skipped = true;
      return info;
    }
    apply_model_step();
    if (phase == UpdatePhase::training) {
      // The rollout latents z_0..z_{H-1} from before the model step, detached.
      const S loss = policy_forward(trace_.zs.leftCols(n), batch.expert_mean, batch.expert_std,
                                    noise.policy != nullptr ? *noise.policy : draw_noise(n), batch.size, true);
      policy_backward(batch.expert_mean, batch.expert_std, batch.size);
      const S pi_norm = nn::global_norm<S>({policy_grads_});
      info.policy_loss = loss;
      info.policy_grad_norm = pi_norm;
      if (std::isfinite(loss) && std::isfinite(pi_norm)) {
        apply_policy_step();
        info.policy_updated = true;
      }
      info.policy_std = trace_.pi_std.mean();
      info.policy_entropy = -trace_.log_prob.mean();
      info.kl = trace_.kl.mean();
    }
    update_target();
    info.scale = scale_.value();
    return info;
  }

  /// Step 1 (docs/algorithm.md §3.1): y_t = Σ_{k<N} γ^k r̂_k + γ^N · mean V_target(z_N)
  /// from each ẑ_t = encoder(o_t), t < H, along a rollout that samples π (acting
  /// bounds); `eps` is the first step's noise. Writes trace().true_zs and td_targets.
  void compute_td_targets(const TrainingBatch<D, S>& batch, const Batch<action_dim>& eps) {
    check_batch(batch);
    const Index b = batch.size;
    const Index n = Index{batch.horizon} * b;
    check_size("compute_td_targets: eps columns", n, eps.cols());
    Trace& tr = trace_;
    ensure_train_workspace((batch.horizon + 1) * b);
    Workspace& ws = train_ws_;
    tr.true_zs.resize(latent_dim, (batch.horizon + 1) * b);
    model_.encode(batch.obs, tr.true_zs, ws);

    tr.td_policy_mean.resize(action_dim, n);
    tr.td_policy_std.resize(action_dim, n);
    tr.td_action.resize(action_dim, n);
    tr.td_reward.resize(1, n);
    tr.td_next_z.resize(latent_dim, n);
    tr.td_targets.setZero(1, n);
    rollout_z_ = tr.true_zs.leftCols(n);
    rollout_a_.resize(action_dim, n);
    const LogStdBounds& bounds = model_.config().log_std;
    double discount = 1.0;
    for (int k = 0; k < config_.td_horizon; ++k) {
      const Batch<action_dim>& e = k == 0 ? eps : draw_noise(n);
      nn::BatchRef<S, action_dim> mean_ref(tr.td_policy_mean), std_ref(tr.td_policy_std);
      model_.sample_policy(rollout_z_, e, bounds, rollout_a_, ws, k == 0 ? &mean_ref : nullptr,
                           k == 0 ? &std_ref : nullptr);
      model_.reward(rollout_z_, rollout_a_, tr.td_reward, ws);
      if (k == 0) {
        tr.td_action = rollout_a_;
        tr.td_reward_logits = ws.logits.leftCols(n);
      }
      tr.td_targets += static_cast<S>(discount) * tr.td_reward;
      model_.next(rollout_z_, rollout_a_, tr.td_next_z, ws);
      rollout_z_ = tr.td_next_z;
      discount *= model_.discount();
    }
    tr.td_target_value.resize(1, n);
    tr.td_target_members.resize(num_q, n);
    for (auto& logits : tr.td_target_logits) logits.resize(num_bins, n);
    model_.ensemble_value(target_value_.data(), rollout_z_, tr.td_target_value, ws, rng_, &tr.td_target_logits,
                          &tr.td_target_members);
    tr.td_targets += static_cast<S>(discount) * tr.td_target_value;
  }

  /// Step 2 (docs/algorithm.md §3.2): the latent rollout and the model losses (training
  /// mode: value dropout active), against the targets of compute_td_targets. Keeps what
  /// model_backward needs.
  ModelLosses<S> model_forward(const TrainingBatch<D, S>& batch) {
    check_batch(batch);
    const int h = batch.horizon;
    const Index b = batch.size;
    const Index n = Index{h} * b;
    BMPC_ASSERT(trace_.td_targets.cols() == n, "model_forward: compute_td_targets first");
    Trace& tr = trace_;
    const S* params = model_.model_params().data();
    tr.zs.resize(latent_dim, (h + 1) * b);
    tr.za.resize(za_dim, n);
    tapes_.dynamics.resize(static_cast<std::size_t>(h));
    tr.zs.leftCols(b) = model_.encoder().forward_train(params + ModelType::encoder_offset, batch.obs.leftCols(b),
                                                        tapes_.encoder, rng_);
    for (int t = 0; t < h; ++t) {
      tr.za.middleCols(t * b, b).topRows(latent_dim) = tr.zs.middleCols(t * b, b);
      tr.za.middleCols(t * b, b).bottomRows(action_dim) = batch.action.middleCols(t * b, b);
      tr.zs.middleCols((t + 1) * b, b) =
          model_.dynamics().forward_train(params + ModelType::dynamics_offset, tr.za.middleCols(t * b, b),
                                          tapes_.dynamics[static_cast<std::size_t>(t)], rng_);
    }
    const auto& reward_logits =
        model_.reward_net().forward_train(params + ModelType::reward_offset, tr.za, tapes_.reward, rng_);
    for (int q = 0; q < num_q; ++q) {
      value_train_.forward_train(model_.value_params(q), tr.zs.leftCols(n), tapes_.value[q], rng_);
    }

    const TwoHot<num_bins>& two_hot = model_.two_hot();
    ModelLosses<S> losses;
    tr.consistency_per_step.assign(static_cast<std::size_t>(h), S(0));
    tr.reward_ce.resize(1, n);
    tr.value_ce.resize(num_q, n);
    d_reward_logits_.resize(num_bins, n);
    for (int q = 0; q < num_q; ++q) d_value_logits_[q].resize(num_bins, n);
    double weight = 1.0;
    for (int t = 0; t < h; ++t) {
      const S consistency =
          (tr.zs.middleCols((t + 1) * b, b) - tr.true_zs.middleCols((t + 1) * b, b)).squaredNorm() /
          static_cast<S>(latent_dim * b);
      tr.consistency_per_step[static_cast<std::size_t>(t)] = consistency;
      S reward_sum = 0, value_sum = 0;
      for (Index j = t * b; j < (t + 1) * b; ++j) {
        auto grad = d_reward_logits_.col(j);
        tr.reward_ce(0, j) = two_hot.cross_entropy(reward_logits.col(j), batch.reward(0, j), &grad);
        reward_sum += tr.reward_ce(0, j);
        for (int q = 0; q < num_q; ++q) {
          auto vgrad = d_value_logits_[q].col(j);
          tr.value_ce(q, j) = two_hot.cross_entropy(tapes_.value[q].output().col(j), tr.td_targets(0, j), &vgrad);
          value_sum += tr.value_ce(q, j);
        }
      }
      const S w = static_cast<S>(weight);
      losses.consistency += w * consistency;
      losses.reward += w * reward_sum / static_cast<S>(b);
      losses.value += w * value_sum / static_cast<S>(b * num_q);
      weight *= config_.rho;
    }
    losses.consistency /= static_cast<S>(h);
    losses.reward /= static_cast<S>(h);
    losses.value /= static_cast<S>(h);
    losses.total = static_cast<S>(config_.consistency_coef) * losses.consistency +
                   static_cast<S>(config_.reward_coef) * losses.reward +
                   static_cast<S>(config_.value_coef) * losses.value;
    return losses;
  }

  /// Step 3: ∂total/∂θ of the last model_forward into model_grads() (zeroed first).
  void model_backward(const TrainingBatch<D, S>& batch) {
    const int h = batch.horizon;
    const Index b = batch.size;
    const Index n = Index{h} * b;
    Trace& tr = trace_;
    const S* params = model_.model_params().data();
    grads_.setZero();
    dz_.setZero(latent_dim, (h + 1) * b);
    dza_.resize(za_dim, n);

    // Per-column weights ρ^t · coef / (H · B [· num_q]) of the cross-entropy gradients.
    double weight = 1.0;
    for (int t = 0; t < h; ++t) {
      const S wr = static_cast<S>(config_.reward_coef * weight / (h * b));
      const S wv = static_cast<S>(config_.value_coef * weight / (h * b * num_q));
      d_reward_logits_.middleCols(t * b, b) *= wr;
      for (int q = 0; q < num_q; ++q) d_value_logits_[q].middleCols(t * b, b) *= wv;
      const S wc = static_cast<S>(config_.consistency_coef * weight * 2.0 / (h * b * latent_dim));
      dz_.middleCols((t + 1) * b, b) +=
          wc * (tr.zs.middleCols((t + 1) * b, b) - tr.true_zs.middleCols((t + 1) * b, b));
      weight *= config_.rho;
    }
    model_.reward_net().backward(params + ModelType::reward_offset, tapes_.reward, d_reward_logits_,
                                 grads_.data() + ModelType::reward_offset, dza_);
    dz_.leftCols(n) += dza_.topRows(latent_dim);
    dz_value_.resize(latent_dim, n);
    for (int q = 0; q < num_q; ++q) {
      const Index at = ModelType::value_offset + q * Value::param_count;
      value_train_.backward(params + at, tapes_.value[q], d_value_logits_[q], grads_.data() + at, dz_value_);
      dz_.leftCols(n) += dz_value_;
    }
    dza_step_.resize(za_dim, b);
    for (int t = h - 1; t >= 0; --t) {
      model_.dynamics().backward(params + ModelType::dynamics_offset, tapes_.dynamics[static_cast<std::size_t>(t)],
                                 dz_.middleCols((t + 1) * b, b), grads_.data() + ModelType::dynamics_offset,
                                 dza_step_);
      dz_.middleCols(t * b, b) += dza_step_.topRows(latent_dim);
    }
    model_.encoder().backward(params + ModelType::encoder_offset, tapes_.encoder, dz_.leftCols(b),
                              grads_.data() + ModelType::encoder_offset);
  }

  /// Step 4 (docs/algorithm.md §3.3): global-norm clip of all model gradients, then
  /// Adam (encoder lr × scale). Returns the norm before clipping.
  S apply_model_step() {
    const S norm = nn::clip_grad_norm<S>({grads_}, static_cast<S>(config_.grad_clip_norm));
    const nn::AdamConfig base{.lr = config_.lr, .beta1 = config_.adam_beta1, .beta2 = config_.adam_beta2,
                              .eps = config_.adam_eps};
    nn::AdamConfig encoder = base;
    encoder.lr = config_.lr * config_.enc_lr_scale;
    const Index enc = Encoder::param_count;
    auto& params = model_.model_params();
    nn::adam_step<S>(encoder, encoder_adam_, params.head(enc), grads_.head(enc));
    nn::adam_step<S>(base, rest_adam_, params.tail(model_param_count - enc), grads_.tail(model_param_count - enc));
    return norm;
  }

  /// Step 5 (docs/algorithm.md §4): the imitation loss on latents `zs` (latent × H ·
  /// size, detached) against the expert (NaN entries read as N(0, 1)), with policy noise
  /// `eps`. With `update_scale`, the running scale first moves from the t = 0 KL values.
  /// Returns mean_t ρ^t · mean_b (KL_t / S - entropy_coef · scaled_entropy_t).
  S policy_forward(ConstRef<latent_dim> zs, const Batch<action_dim>& expert_mean, const Batch<action_dim>& expert_std,
                   const Batch<action_dim>& eps, Index batch_size, bool update_scale) {
    const Index n = zs.cols();
    const Index b = batch_size;
    BMPC_ASSERT(b > 0 && n % b == 0, "policy_forward: columns must be whole steps");
    const int h = static_cast<int>(n / b);
    check_size("policy_forward: expert_mean columns", n, expert_mean.cols());
    check_size("policy_forward: expert_std columns", n, expert_std.cols());
    check_size("policy_forward: eps columns", n, eps.cols());
    Trace& tr = trace_;
    const auto& out = model_.policy_net().forward_train(model_.policy_params().data(), zs, tapes_.policy, rng_);
    tr.pi_mean.resize(action_dim, n);
    tr.pi_log_std.resize(action_dim, n);
    tr.pi_std.resize(action_dim, n);
    tr.kl_per_dim.resize(action_dim, n);
    tr.log_prob.resize(1, n);
    tr.scaled_entropy.resize(1, n);
    tr.kl.resize(1, n);
    const LogStdBounds& bounds = model_.config().log_std;
    for (Index j = 0; j < n; ++j) {
      S lp = 0, kl = 0;
      for (int i = 0; i < action_dim; ++i) {
        const S mu = policy_head::mean(out(i, j));
        const S log_std = bounds.squash(out(action_dim + i, j));
        tr.pi_mean(i, j) = mu;
        tr.pi_log_std(i, j) = log_std;
        tr.pi_std(i, j) = std::exp(log_std);
        const S d = kl_normal(mu, log_std, expert_mu(expert_mean(i, j)), expert_sigma(expert_std(i, j)));
        tr.kl_per_dim(i, j) = d;
        kl += d;
        lp += policy_head::log_prob_term(eps(i, j), log_std);
      }
      tr.kl(0, j) = kl / static_cast<S>(action_dim);
      tr.log_prob(0, j) = lp;
      tr.scaled_entropy(0, j) = scaled_entropy(lp, action_dim);
    }
    if (update_scale) tr.scale_step = scale_.update(tr.kl.data(), static_cast<std::size_t>(b));
    const S scale = scale_.value();
    const S entropy_coef = static_cast<S>(config_.entropy_coef);
    tr.policy_per_step.assign(static_cast<std::size_t>(h), S(0));
    S loss = 0;
    double weight = 1.0;
    for (int t = 0; t < h; ++t) {
      S sum = 0;
      for (Index j = t * b; j < (t + 1) * b; ++j) sum += tr.kl(0, j) / scale - entropy_coef * tr.scaled_entropy(0, j);
      const S per_step = sum / static_cast<S>(b);
      tr.policy_per_step[static_cast<std::size_t>(t)] = per_step;
      loss += static_cast<S>(weight) * per_step;
      weight *= config_.rho;
    }
    return loss / static_cast<S>(h);
  }

  /// Step 6: ∂(policy loss)/∂θ_π of the last policy_forward into policy_grads().
  void policy_backward(const Batch<action_dim>& expert_mean, const Batch<action_dim>& expert_std, Index batch_size) {
    const Trace& tr = trace_;
    const auto& out = tapes_.policy.output();
    const Index n = out.cols();
    const Index b = batch_size;
    const int h = static_cast<int>(n / b);
    const S scale = scale_.value();
    const S entropy_coef = static_cast<S>(config_.entropy_coef);
    const LogStdBounds& bounds = model_.config().log_std;
    d_policy_out_.resize(2 * action_dim, n);
    double weight = 1.0;
    for (int t = 0; t < h; ++t) {
      const S w = static_cast<S>(weight / (h * b));
      const S d_kl = w / (static_cast<S>(action_dim) * scale);  // ∂loss/∂KL_i
      const S d_entropy = -entropy_coef * w;                    // ∂loss/∂scaled_entropy
      for (Index j = t * b; j < (t + 1) * b; ++j) {
        const S d_entropy_log_std = d_entropy * scaled_entropy_grad_log_std(tr.log_prob(0, j), action_dim);
        for (int i = 0; i < action_dim; ++i) {
          const S mu = tr.pi_mean(i, j);
          const S sigma_e = expert_sigma(expert_std(i, j));
          const S d_mu = d_kl * kl_normal_grad_mu(mu, expert_mu(expert_mean(i, j)), sigma_e);
          const S d_log_std = d_kl * kl_normal_grad_log_std(tr.pi_log_std(i, j), sigma_e) + d_entropy_log_std;
          d_policy_out_(i, j) = d_mu * policy_head::mean_derivative(mu);
          d_policy_out_(action_dim + i, j) = d_log_std * bounds.squash_derivative(out(action_dim + i, j));
        }
      }
      weight *= config_.rho;
    }
    policy_grads_.setZero();
    model_.policy_net().backward(model_.policy_params().data(), tapes_.policy, d_policy_out_, policy_grads_.data());
  }

  /// Step 7: clip the policy gradient and take the policy's Adam step (eps 1e-5).
  S apply_policy_step() {
    const S norm = nn::clip_grad_norm<S>({policy_grads_}, static_cast<S>(config_.pi_grad_clip_norm));
    nn::adam_step<S>(nn::AdamConfig{.lr = config_.pi_lr, .beta1 = config_.adam_beta1, .beta2 = config_.adam_beta2,
                                    .eps = config_.pi_adam_eps},
                     policy_adam_, model_.policy_params(), policy_grads_);
    return norm;
  }

  /// Step 8 (docs/algorithm.md §1.4): θ̄ ← θ̄ + τ (θ - θ̄) for every target value parameter.
  void update_target() {
    nn::polyak_update<S>(target_value_,
                         model_.model_params().segment(ModelType::value_offset, ModelType::value_param_count),
                         static_cast<S>(config_.tau));
  }

 private:
  struct Tapes {
    typename Encoder::Tape encoder;
    std::vector<typename Dynamics::Tape> dynamics;
    typename Reward::Tape reward;
    std::array<typename Value::Tape, num_q> value;
    typename Policy::Tape policy;
  };

  template <typename Self, typename V>
  static void visit_state_of(Self& self, V& v) {
    v.tensor("learner.target_value", state::span(self.target_value_), Check::finite, Kind::trainable);
    auto adam = [&](auto& a, const char* m, const char* sq, const char* step) {
      v.tensor(m, state::span(a.exp_avg), Check::finite, Kind::trainable);
      v.tensor(sq, state::span(a.exp_avg_sq), Check::non_negative, Kind::trainable);
      v.tensor(step, state::one(a.step), Check::count, Kind::trainable);
    };
    adam(self.encoder_adam_, "learner.adam.encoder.m", "learner.adam.encoder.v", "learner.adam.encoder.step");
    adam(self.rest_adam_, "learner.adam.rest.m", "learner.adam.rest.v", "learner.adam.rest.step");
    adam(self.policy_adam_, "learner.adam.policy.m", "learner.adam.policy.v", "learner.adam.policy.step");
    v.tensor("learner.scale", state::one(self.scale_.storage()), Check::positive, Kind::trainable);
    v.generator("learner.rng", self.rng_);
  }

  static S expert_mu(S m) noexcept { return std::isnan(m) ? S(0) : m; }
  static S expert_sigma(S s) noexcept { return std::isnan(s) ? S(1) : s; }

  // Fresh standard-normal noise of `n` columns from the learner's generator.
  const Batch<action_dim>& draw_noise(Index n) {
    noise_.resize(action_dim, n);
    rng_.fill_normal(noise_.data(), noise_.size());
    return noise_;
  }

  void check_batch(const TrainingBatch<D, S>& batch) const {
    if (batch.horizon < 1 || batch.size < 1) throw SizeError("TrainingBatch: empty batch");
    const Index n = Index{batch.horizon} * batch.size;
    check_size("TrainingBatch.obs columns", (batch.horizon + 1) * batch.size, batch.obs.cols());
    check_size("TrainingBatch.action columns", n, batch.action.cols());
    check_size("TrainingBatch.reward columns", n, batch.reward.cols());
    check_size("TrainingBatch.expert_mean columns", n, batch.expert_mean.cols());
    check_size("TrainingBatch.expert_std columns", n, batch.expert_std.cols());
  }

  void ensure_train_workspace(Index capacity) {
    if (train_ws_.capacity < capacity) train_ws_ = model_.make_workspace(capacity);
  }

  LearnerConfig config_;
  ModelType model_;
  Value value_train_;  // the value net's structure with the training dropout
  RunningScale<S> scale_;
  Rng rng_;
  nn::Arena<S> grads_, policy_grads_, target_value_;
  nn::AdamState<S> encoder_adam_, rest_adam_, policy_adam_;

  // Training scratch (grows on the first update, then reused).
  Trace trace_;
  Tapes tapes_;
  Workspace train_ws_;
  Batch<action_dim> noise_, rollout_a_;
  Batch<latent_dim> rollout_z_, dz_, dz_value_;
  Batch<za_dim> dza_, dza_step_;
  Batch<num_bins> d_reward_logits_;
  std::array<Batch<num_bins>, num_q> d_value_logits_;
  Batch<2 * D.action> d_policy_out_;
};

}  // namespace bmpc
