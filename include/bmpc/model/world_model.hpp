#pragma once
/// \file
/// \brief The latent world model (encoder, dynamics, reward, value ensemble with its
/// Polyak target, policy prior) and BMPC's update (spec §1, §3, §4).

#include <Eigen/Core>
#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <string>
#include <vector>

#include "bmpc/detail/macros.hpp"
#include "bmpc/error.hpp"
#include "bmpc/math/gaussian.hpp"
#include "bmpc/math/random.hpp"
#include "bmpc/math/running_scale.hpp"
#include "bmpc/math/two_hot.hpp"
#include "bmpc/model/config.hpp"
#include "bmpc/model/dims.hpp"
#include "bmpc/model/networks.hpp"
#include "bmpc/nn/init.hpp"
#include "bmpc/nn/optim.hpp"
#include "bmpc/nn/tensor.hpp"

namespace bmpc {

/// \brief One training batch of `size` sequences of H + 1 steps, time-major: column
/// t · size + b holds step t of sequence b.
/// \tparam D the sizes
/// \tparam S scalar type
template <Dims D, typename S = float>
struct TrainingBatch {
  int horizon = 0;                     ///< H: model steps per sequence
  nn::Index size = 0;                  ///< sequences per batch
  nn::Batch<S, D.obs> obs;             ///< o_0..o_H: obs × (H + 1) · size
  nn::Batch<S, D.action> action;       ///< a_0..a_{H-1}: action × H · size
  nn::Batch<S, 1> reward;              ///< r_0..r_{H-1}: 1 × H · size
  nn::Batch<S, D.action> expert_mean;  ///< planner's μᴱ at o_t: action × H · size; NaN reads as 0
  nn::Batch<S, D.action> expert_std;   ///< planner's σᴱ at o_t: action × H · size; NaN reads as 1

  /// Sets horizon = `h`, size = `n` and resizes every batch to match.
  void resize(int h, nn::Index n) {
    horizon = h;
    size = n;
    obs.resize(D.obs, (h + 1) * n);
    action.resize(D.action, h * n);
    reward.resize(1, h * n);
    expert_mean.resize(D.action, h * n);
    expert_std.resize(D.action, h * n);
  }
};

/// Losses of the model step (spec §3), already weighted by ρ^t and averaged.
/// \tparam S scalar type
template <typename S>
struct ModelLosses {
  S consistency = 0;  ///< mean squared error of z_{t+1} against ẑ_{t+1} = encoder(o_{t+1})
  S reward = 0;       ///< cross-entropy of the reward logits against two-hot r_t
  S value = 0;        ///< cross-entropy of each value member against two-hot y_t, mean over members
  S total = 0;  ///< c_cons · consistency + c_rew · reward + c_val · value
};

/// What one update reports.
/// \tparam S scalar type
template <typename S>
struct UpdateInfo {
  ModelLosses<S> model;    ///< losses of the model step
  S model_grad_norm = 0;   ///< before clipping
  S policy_loss = 0;       ///< imitation loss (spec §4); 0 when pretraining or skipped
  S policy_grad_norm = 0;  ///< before clipping
  S scale = 1;             ///< running KL scale after the update
  S policy_std = 0;        ///< mean σ of the policy over the batch
  S policy_entropy = 0;    ///< mean -log p of the policy samples
  S kl = 0;                ///< mean KL(π ‖ expert), unscaled
  bool policy_updated = false;  ///< the policy step was taken (finite loss and gradient)
  bool skipped = false;    ///< a non-finite loss or gradient: nothing was changed
};

/// \brief The world model and its optimisers.
///
/// Parameters: one model arena, encoder | dynamics | reward | value_0 … value_{q-1}
/// (one gradient arena of the same layout), a policy arena and a target-value arena.
/// Inference calls (encode, next, reward, value, policy) take a Workspace sized once
/// and allocate nothing; `update` runs the spec's full update.
/// \tparam D the sizes
/// \tparam S scalar type (float; double for the reference and gradient tests)
template <Dims D, typename S = float>
class WorldModel {
 public:
  using Scalar = S;                          ///< the scalar type
  using Nets = Networks<D, S>;               ///< the network types
  using Encoder = typename Nets::Encoder;    ///< obs → latent
  using Dynamics = typename Nets::Dynamics;  ///< [z, a] → next latent
  using Reward = typename Nets::Reward;      ///< [z, a] → reward logits
  using Value = typename Nets::Value;        ///< z → value logits (one ensemble member)
  using Policy = typename Nets::Policy;      ///< z → (μ_raw, s_raw)
  using Index = nn::Index;                   ///< sizes and column indices
  /// A batch of `Rows` features × samples.
  template <int Rows>
  using Batch = nn::Batch<S, Rows>;
  /// A writable view of a batch.
  template <int Rows>
  using Ref = nn::BatchRef<S, Rows>;
  /// A read-only view of a batch.
  template <int Rows>
  using ConstRef = nn::ConstBatchRef<S, Rows>;

  static constexpr Dims dims = D;                     ///< the sizes
  static constexpr int obs_dim = D.obs;               ///< observation size
  static constexpr int action_dim = D.action;         ///< action size
  static constexpr int latent_dim = D.latent;         ///< latent size
  static constexpr int num_q = D.num_q;               ///< value-ensemble size
  static constexpr int num_bins = D.num_bins;         ///< two-hot support points
  static constexpr int za_dim = D.latent + D.action;  ///< rows of [z; a]

  /// Start of the encoder's parameters in the model arena (in scalars).
  static constexpr Index encoder_offset = 0;
  /// Start of the dynamics' parameters in the model arena.
  static constexpr Index dynamics_offset = Encoder::param_count;
  /// Start of the reward net's parameters in the model arena.
  static constexpr Index reward_offset = dynamics_offset + Dynamics::param_count;
  /// Start of value member 0 in the model arena; member q starts q · Value::param_count later.
  static constexpr Index value_offset = reward_offset + Reward::param_count;
  /// Scalars in the model arena (and in its gradient arena).
  static constexpr Index model_param_count = value_offset + Index{num_q} * Value::param_count;
  /// Scalars in the policy arena.
  static constexpr Index policy_param_count = Policy::param_count;

  /// Scratch of the inference calls, for at most `capacity` samples per call.
  struct Workspace {
    typename Encoder::Workspace encoder;    ///< encoder scratch
    typename Dynamics::Workspace dynamics;  ///< dynamics scratch
    typename Reward::Workspace reward;      ///< reward net scratch
    typename Value::Workspace value;        ///< value net scratch (shared by the members)
    typename Policy::Workspace policy;      ///< policy scratch
    Batch<za_dim> za;                       ///< [z; a]: za_dim × capacity
    Batch<num_bins> logits;                 ///< reward or value logits: num_bins × capacity
    Batch<2 * D.action> policy_out;         ///< (μ_raw; s_raw): 2 · action × capacity
    Batch<1> member;                        ///< one member's decoded value: 1 × capacity
    Index capacity = 0;                     ///< most samples (columns) per call
  };

  /// Everything one update computed, kept for inspection (time-major columns).
  struct Trace {
    // TD target (no gradient). With td_horizon N > 1, the policy and reward-logit
    // entries hold the first imagined step, td_reward and td_next_z the last one.
    Batch<latent_dim> true_zs;         ///< ẑ_0..ẑ_H = encoder(o_t)
    Batch<action_dim> td_policy_mean;  ///< tanh(μ_raw) at ẑ_t, t < H
    Batch<action_dim> td_policy_std;   ///< σ at ẑ_t, log σ squashed into config().log_std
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
    /// Policy log σ, squashed into config().log_std.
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

  /// Validates `config` (throws ConfigError), allocates every arena and initialises
  /// the parameters from a generator seeded with `seed`.
  explicit WorldModel(const ModelConfig& config = {}, std::uint64_t seed = 0)
      : config_((config.validate(), config)),
        two_hot_(config.vmin, config.vmax),
        scale_(typename RunningScale<S>::Options{.tau = config.scale_tau}),
        rng_(seed) {
    value_.template layer<0>().set_dropout(config_.value_dropout);
    params_ = nn::Arena<S>::Zero(model_param_count);
    grads_ = nn::Arena<S>::Zero(model_param_count);
    policy_params_ = nn::Arena<S>::Zero(policy_param_count);
    policy_grads_ = nn::Arena<S>::Zero(policy_param_count);
    target_value_ = nn::Arena<S>::Zero(Index{num_q} * Value::param_count);
    encoder_adam_ = nn::AdamState<S>(Encoder::param_count);
    rest_adam_ = nn::AdamState<S>(model_param_count - Encoder::param_count);
    policy_adam_ = nn::AdamState<S>(policy_param_count);
    initialize();
  }

  /// Re-initialises every parameter as the spec says (§1) and resets the optimisers,
  /// the running scale and the target.
  void initialize() {
    encoder_.init(params_.data() + encoder_offset, rng_);
    dynamics_.init(params_.data() + dynamics_offset, rng_);
    reward_.init(params_.data() + reward_offset, rng_,
                 nn::InitOptions{.last_layer = nn::LastLayer::zero});
    const nn::InitOptions value_init =
        config_.value_init == ValueInit::spec
            ? nn::InitOptions{.last_layer = nn::LastLayer::zero}
            : nn::InitOptions{.scheme = nn::InitScheme::torch_default,
                              .last_layer = nn::LastLayer::zero_weight};
    for (int q = 0; q < num_q; ++q) value_.init(value_params(q), rng_, value_init);
    policy_.init(policy_params_.data(), rng_);
    target_value_ = params_.segment(value_offset, target_value_.size());
    encoder_adam_.reset();
    rest_adam_.reset();
    policy_adam_.reset();
    scale_.set_value(static_cast<S>(scale_.options().initial));
  }

  /// The validated configuration.
  const ModelConfig& config() const noexcept { return config_; }
  /// The two-hot codec of rewards and values (support [vmin, vmax], symlog space).
  const TwoHot<num_bins>& two_hot() const noexcept { return two_hot_; }
  /// The model's generator (initialisation, dropout, default update noise).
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

  // ---------------------------------------------------------------- parameters

  /// The model arena: encoder | dynamics | reward | value_0 … value_{q-1}.
  nn::Arena<S>& model_params() noexcept { return params_; }
  /// The model arena: encoder | dynamics | reward | value_0 … value_{q-1}.
  const nn::Arena<S>& model_params() const noexcept { return params_; }
  /// Gradients of the model arena, same layout.
  nn::Arena<S>& model_grads() noexcept { return grads_; }
  /// The policy arena.
  nn::Arena<S>& policy_params() noexcept { return policy_params_; }
  /// The policy arena.
  const nn::Arena<S>& policy_params() const noexcept { return policy_params_; }
  /// Gradients of the policy arena.
  nn::Arena<S>& policy_grads() noexcept { return policy_grads_; }
  /// The Polyak target of the value ensemble: num_q value blocks.
  nn::Arena<S>& target_value_params() noexcept { return target_value_; }
  /// The Polyak target of the value ensemble: num_q value blocks.
  const nn::Arena<S>& target_value_params() const noexcept { return target_value_; }
  /// Adam state of the encoder parameters (lr × enc_lr_scale).
  nn::AdamState<S>& encoder_adam() noexcept { return encoder_adam_; }
  /// Adam state of the encoder parameters (lr × enc_lr_scale).
  const nn::AdamState<S>& encoder_adam() const noexcept { return encoder_adam_; }
  /// Adam state of the rest of the model arena (dynamics, reward, values).
  nn::AdamState<S>& rest_adam() noexcept { return rest_adam_; }
  /// Adam state of the rest of the model arena (dynamics, reward, values).
  const nn::AdamState<S>& rest_adam() const noexcept { return rest_adam_; }
  /// Adam state of the policy.
  nn::AdamState<S>& policy_adam() noexcept { return policy_adam_; }
  /// Adam state of the policy.
  const nn::AdamState<S>& policy_adam() const noexcept { return policy_adam_; }

  /// Parameters of value member `q` (0 ≤ q < num_q) inside the model arena.
  S* value_params(int q) noexcept { return params_.data() + value_offset + q * Value::param_count; }
  /// Parameters of value member `q` (0 ≤ q < num_q) inside the model arena.
  const S* value_params(int q) const noexcept {
    return params_.data() + value_offset + q * Value::param_count;
  }
  /// Parameters of target member `q` (0 ≤ q < num_q).
  const S* target_params(int q) const noexcept {
    return target_value_.data() + q * Value::param_count;
  }

  /// Visits every parameter tensor with its gradient: f(name, info, param, grad), names
  /// "encoder.layer0.linear.weight", "value.q1.layer2.linear.bias",
  /// "target_value.q0.…" (grad nullptr), "policy.…".
  template <typename F>
  void for_each_tensor(F&& f) {
    visit<Encoder>(f, "encoder.", params_.data() + encoder_offset, grads_.data() + encoder_offset);
    visit<Dynamics>(f, "dynamics.", params_.data() + dynamics_offset,
                    grads_.data() + dynamics_offset);
    visit<Reward>(f, "reward.", params_.data() + reward_offset, grads_.data() + reward_offset);
    for (int q = 0; q < num_q; ++q) {
      const Index at = value_offset + q * Value::param_count;
      visit<Value>(f, "value.q" + std::to_string(q) + ".", params_.data() + at, grads_.data() + at);
    }
    for (int q = 0; q < num_q; ++q) {
      visit<Value>(f, "target_value.q" + std::to_string(q) + ".",
                   target_value_.data() + q * Value::param_count, static_cast<S*>(nullptr));
    }
    visit<Policy>(f, "policy.", policy_params_.data(), policy_grads_.data());
  }

  // ---------------------------------------------------------------- inference

  /// A Workspace for calls of at most `capacity` samples.
  Workspace make_workspace(Index capacity) const {
    Workspace ws;
    ws.capacity = capacity;
    ws.encoder = encoder_.make_workspace(capacity);
    ws.dynamics = dynamics_.make_workspace(capacity);
    ws.reward = reward_.make_workspace(capacity);
    ws.value = value_.make_workspace(capacity);
    ws.policy = policy_.make_workspace(capacity);
    ws.za.resize(za_dim, capacity);
    ws.logits.resize(num_bins, capacity);
    ws.policy_out.resize(2 * D.action, capacity);
    ws.member.resize(1, capacity);
    return ws;
  }

  /// z = encoder(obs).
  BMPC_NONBLOCKING void encode(ConstRef<obs_dim> obs, Ref<latent_dim> z, Workspace& ws) const
      noexcept {
    encoder_.forward(params_.data() + encoder_offset, obs, z, ws.encoder);
  }

  /// z' = dynamics([z, a]).
  BMPC_NONBLOCKING void next(ConstRef<latent_dim> z, ConstRef<action_dim> a,
                             Ref<latent_dim> z_next, Workspace& ws) const noexcept {
    auto za = concat(z, a, ws);
    dynamics_.forward(params_.data() + dynamics_offset, za, z_next, ws.dynamics);
  }

  /// r̂ = decoded reward([z, a]).
  BMPC_NONBLOCKING void reward(ConstRef<latent_dim> z, ConstRef<action_dim> a, Ref<1> r,
                               Workspace& ws) const noexcept {
    auto za = concat(z, a, ws);
    auto logits = ws.logits.leftCols(z.cols());
    reward_.forward(params_.data() + reward_offset, za, logits, ws.reward);
    two_hot_.decode_batch(logits, r);
  }

  /// Mean decoded value of the online ensemble in eval mode (two members drawn with
  /// `rng` when num_q > 2).
  BMPC_NONBLOCKING void value(ConstRef<latent_dim> z, Ref<1> v, Workspace& ws, Rng& rng) const
      noexcept {
    ensemble_value(params_.data() + value_offset, z, v, ws, rng, nullptr, nullptr);
  }

  /// Mean decoded value of the target ensemble.
  BMPC_NONBLOCKING void target_value(ConstRef<latent_dim> z, Ref<1> v, Workspace& ws, Rng& rng) const
      noexcept {
    ensemble_value(target_value_.data(), z, v, ws, rng, nullptr, nullptr);
  }

  /// Policy sample a = clamp(tanh(μ_raw) + σ ε, -1, 1) with log σ squashed into
  /// `bounds`; optionally also the mean tanh(μ_raw) and σ.
  BMPC_NONBLOCKING void policy(ConstRef<latent_dim> z, ConstRef<action_dim> eps,
                               const LogStdBounds& bounds, Ref<action_dim> action,
                               Workspace& ws, Ref<action_dim>* mean = nullptr,
                               Ref<action_dim>* std = nullptr) const noexcept {
    const Index n = z.cols();
    auto out = ws.policy_out.leftCols(n);
    policy_.forward(policy_params_.data(), z, out, ws.policy);
    for (Index j = 0; j < n; ++j) {
      for (int i = 0; i < action_dim; ++i) {
        const S mu = std::tanh(out(i, j));
        const S sigma = std::exp(bounds.squash(out(action_dim + i, j)));
        action(i, j) = std::clamp(mu + sigma * eps(i, j), S(-1), S(1));
        if (mean != nullptr) (*mean)(i, j) = mu;
        if (std != nullptr) (*std)(i, j) = sigma;
      }
    }
  }

  /// The network policy's deterministic action tanh(μ_raw) (spec §6, evaluation).
  BMPC_NONBLOCKING void policy_mean(ConstRef<latent_dim> z, Ref<action_dim> mean,
                                    Workspace& ws) const noexcept {
    auto out = ws.policy_out.leftCols(z.cols());
    policy_.forward(policy_params_.data(), z, out, ws.policy);
    mean = out.topRows(action_dim).array().tanh().matrix();
  }

  // ---------------------------------------------------------------- update

  /// The spec's full update on one batch (§3 then §4 then the target update):
  /// TD targets, model loss, clip and Adam step; unless `pretrain`, the policy
  /// imitation step on the rollout latents; then Polyak averaging of the target.
  /// `eps_td` / `eps_pi` (action × H · size) fix the policy noise; drawn from the
  /// model's generator when null. A non-finite model loss or gradient skips the whole
  /// update and changes nothing; a non-finite policy loss skips the policy step.
  UpdateInfo<S> update(const TrainingBatch<D, S>& batch, bool pretrain = false,
                       const Batch<action_dim>* eps_td = nullptr,
                       const Batch<action_dim>* eps_pi = nullptr) {
    check_batch(batch);
    const Index n = Index{batch.horizon} * batch.size;
    UpdateInfo<S> info;
    if (eps_td == nullptr) {
      noise_.resize(action_dim, n);
      rng_.fill_normal(noise_.data(), noise_.size());
    }
    compute_td_targets(batch, eps_td != nullptr ? *eps_td : noise_);
    info.model = model_forward(batch);
    model_backward(batch);
    const S norm = nn::global_norm<S>({grads_});
    info.model_grad_norm = norm;
    if (!std::isfinite(info.model.total) || !std::isfinite(norm)) {
      info.skipped = true;
      return info;
    }
    apply_model_step();
    if (!pretrain) {
      if (eps_pi == nullptr) {
        noise_.resize(action_dim, n);
        rng_.fill_normal(noise_.data(), noise_.size());
      }
      // The rollout latents z_0..z_{H-1} from before the model step, detached.
      const S loss = policy_forward(trace_.zs.leftCols(n), batch.expert_mean, batch.expert_std,
                                    eps_pi != nullptr ? *eps_pi : noise_, batch.size, true);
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

  /// Step 1 of the update: y_t = Σ_{k<N} γ^k r̂_k + γ^N · mean V_target(z_N) from each
  /// ẑ_t = encoder(o_t), t < H, along a rollout that samples π (bounds `log_std`);
  /// `eps` is the first step's noise. Writes trace().true_zs and trace().td_targets.
  void compute_td_targets(const TrainingBatch<D, S>& batch, const Batch<action_dim>& eps) {
    check_batch(batch);
    const Index b = batch.size;
    const Index n = Index{batch.horizon} * b;
    check_size("compute_td_targets: eps columns", n, eps.cols());
    Trace& tr = trace_;
    ensure_train_workspace((batch.horizon + 1) * b);
    Workspace& ws = train_ws_;
    tr.true_zs.resize(latent_dim, (batch.horizon + 1) * b);
    encode(batch.obs, tr.true_zs, ws);

    tr.td_policy_mean.resize(action_dim, n);
    tr.td_policy_std.resize(action_dim, n);
    tr.td_action.resize(action_dim, n);
    tr.td_reward.resize(1, n);
    tr.td_next_z.resize(latent_dim, n);
    tr.td_targets.setZero(1, n);
    rollout_z_ = tr.true_zs.leftCols(n);
    rollout_a_.resize(action_dim, n);
    double discount = 1.0;
    for (int k = 0; k < config_.td_horizon; ++k) {
      if (k > 0) {
        noise_.resize(action_dim, n);
        rng_.fill_normal(noise_.data(), noise_.size());
      }
      const Batch<action_dim>& e = k == 0 ? eps : noise_;
      Ref<action_dim> mean_ref(tr.td_policy_mean), std_ref(tr.td_policy_std);
      policy(rollout_z_, e, config_.log_std, rollout_a_, ws, k == 0 ? &mean_ref : nullptr,
             k == 0 ? &std_ref : nullptr);
      reward(rollout_z_, rollout_a_, tr.td_reward, ws);
      if (k == 0) {
        tr.td_action = rollout_a_;
        tr.td_reward_logits = ws.logits.leftCols(n);
      }
      tr.td_targets += static_cast<S>(discount) * tr.td_reward;
      next(rollout_z_, rollout_a_, tr.td_next_z, ws);
      rollout_z_ = tr.td_next_z;
      discount *= config_.discount;
    }
    tr.td_target_value.resize(1, n);
    tr.td_target_members.resize(num_q, n);
    for (auto& logits : tr.td_target_logits) logits.resize(num_bins, n);
    ensemble_value(target_value_.data(), rollout_z_, tr.td_target_value, ws, rng_,
                   &tr.td_target_logits, &tr.td_target_members);
    tr.td_targets += static_cast<S>(discount) * tr.td_target_value;
  }

  /// Step 2: the latent rollout and the model losses (training mode: value dropout
  /// active), against the targets of compute_td_targets. Keeps what model_backward needs.
  ModelLosses<S> model_forward(const TrainingBatch<D, S>& batch) {
    check_batch(batch);
    const int h = batch.horizon;
    const Index b = batch.size;
    const Index n = Index{h} * b;
    BMPC_ASSERT(trace_.td_targets.cols() == n, "model_forward: compute_td_targets first");
    Trace& tr = trace_;
    tr.zs.resize(latent_dim, (h + 1) * b);
    tr.za.resize(za_dim, n);
    tapes_.dynamics.resize(static_cast<std::size_t>(h));
    tr.zs.leftCols(b) = encoder_.forward_train(params_.data() + encoder_offset,
                                               batch.obs.leftCols(b), tapes_.encoder, rng_);
    for (int t = 0; t < h; ++t) {
      tr.za.middleCols(t * b, b).topRows(latent_dim) = tr.zs.middleCols(t * b, b);
      tr.za.middleCols(t * b, b).bottomRows(action_dim) = batch.action.middleCols(t * b, b);
      tr.zs.middleCols((t + 1) * b, b) =
          dynamics_.forward_train(params_.data() + dynamics_offset, tr.za.middleCols(t * b, b),
                                  tapes_.dynamics[static_cast<std::size_t>(t)], rng_);
    }
    const auto& reward_logits =
        reward_.forward_train(params_.data() + reward_offset, tr.za, tapes_.reward, rng_);
    for (int q = 0; q < num_q; ++q) {
      value_.forward_train(value_params(q), tr.zs.leftCols(n), tapes_.value[q], rng_);
    }

    ModelLosses<S> losses;
    tr.consistency_per_step.assign(static_cast<std::size_t>(h), S(0));
    tr.reward_ce.resize(1, n);
    tr.value_ce.resize(num_q, n);
    d_reward_logits_.resize(num_bins, n);
    for (int q = 0; q < num_q; ++q) d_value_logits_[q].resize(num_bins, n);
    double weight = 1.0;
    for (int t = 0; t < h; ++t) {
      const S consistency = (tr.zs.middleCols((t + 1) * b, b) - tr.true_zs.middleCols((t + 1) * b, b))
                                .squaredNorm() /
                            static_cast<S>(latent_dim * b);
      tr.consistency_per_step[static_cast<std::size_t>(t)] = consistency;
      S reward_sum = 0, value_sum = 0;
      for (Index j = t * b; j < (t + 1) * b; ++j) {
        auto grad = d_reward_logits_.col(j);
        tr.reward_ce(0, j) = two_hot_.cross_entropy(reward_logits.col(j), batch.reward(0, j), &grad);
        reward_sum += tr.reward_ce(0, j);
        for (int q = 0; q < num_q; ++q) {
          auto vgrad = d_value_logits_[q].col(j);
          tr.value_ce(q, j) = two_hot_.cross_entropy(tapes_.value[q].output().col(j),
                                                     tr.td_targets(0, j), &vgrad);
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
    reward_.backward(params_.data() + reward_offset, tapes_.reward, d_reward_logits_,
                     grads_.data() + reward_offset, dza_);
    dz_.leftCols(n) += dza_.topRows(latent_dim);
    dz_value_.resize(latent_dim, n);
    for (int q = 0; q < num_q; ++q) {
      const Index at = value_offset + q * Value::param_count;
      value_.backward(params_.data() + at, tapes_.value[q], d_value_logits_[q], grads_.data() + at,
                      dz_value_);
      dz_.leftCols(n) += dz_value_;
    }
    dza_step_.resize(za_dim, b);
    for (int t = h - 1; t >= 0; --t) {
      dynamics_.backward(params_.data() + dynamics_offset,
                         tapes_.dynamics[static_cast<std::size_t>(t)], dz_.middleCols((t + 1) * b, b),
                         grads_.data() + dynamics_offset, dza_step_);
      dz_.middleCols(t * b, b) += dza_step_.topRows(latent_dim);
    }
    encoder_.backward(params_.data() + encoder_offset, tapes_.encoder, dz_.leftCols(b),
                      grads_.data() + encoder_offset);
  }

  /// Step 4: global-norm clip of all model gradients, then Adam (encoder lr × scale).
  /// Returns the norm before clipping.
  S apply_model_step() {
    const S norm = nn::clip_grad_norm<S>({grads_}, static_cast<S>(config_.grad_clip_norm));
    const nn::AdamConfig base{.lr = config_.lr, .beta1 = config_.adam_beta1,
                              .beta2 = config_.adam_beta2, .eps = config_.adam_eps};
    nn::AdamConfig encoder = base;
    encoder.lr = config_.lr * config_.enc_lr_scale;
    const Index enc = Encoder::param_count;
    nn::adam_step<S>(encoder, encoder_adam_, params_.head(enc), grads_.head(enc));
    nn::adam_step<S>(base, rest_adam_, params_.tail(model_param_count - enc),
                     grads_.tail(model_param_count - enc));
    return norm;
  }

  /// Step 5: the imitation loss (spec §4) on latents `zs` (latent × H · size, detached)
  /// against the expert (NaN entries read as N(0, 1)), with policy noise `eps`. With
  /// `update_scale`, the running scale first moves from the t = 0 KL values. Returns
  /// mean_t ρ^t · mean_b (KL_t / S - entropy_coef · scaled_entropy_t).
  S policy_forward(ConstRef<latent_dim> zs, const Batch<action_dim>& expert_mean,
                   const Batch<action_dim>& expert_std, const Batch<action_dim>& eps,
                   Index batch_size, bool update_scale) {
    const Index n = zs.cols();
    const Index b = batch_size;
    BMPC_ASSERT(b > 0 && n % b == 0, "policy_forward: columns must be whole steps");
    const int h = static_cast<int>(n / b);
    check_size("policy_forward: expert_mean columns", n, expert_mean.cols());
    check_size("policy_forward: expert_std columns", n, expert_std.cols());
    check_size("policy_forward: eps columns", n, eps.cols());
    Trace& tr = trace_;
    const auto& out = policy_.forward_train(policy_params_.data(), zs, tapes_.policy, rng_);
    tr.pi_mean.resize(action_dim, n);
    tr.pi_log_std.resize(action_dim, n);
    tr.pi_std.resize(action_dim, n);
    tr.kl_per_dim.resize(action_dim, n);
    tr.log_prob.resize(1, n);
    tr.scaled_entropy.resize(1, n);
    tr.kl.resize(1, n);
    const S c = static_cast<S>(log_prob_constant);
    for (Index j = 0; j < n; ++j) {
      S lp = 0, kl = 0;
      for (int i = 0; i < action_dim; ++i) {
        const S mu = std::tanh(out(i, j));
        const S log_std = config_.log_std.squash(out(action_dim + i, j));
        tr.pi_mean(i, j) = mu;
        tr.pi_log_std(i, j) = log_std;
        tr.pi_std(i, j) = std::exp(log_std);
        const S d = kl_normal(mu, log_std, expert_mu(expert_mean(i, j)), expert_sigma(expert_std(i, j)));
        tr.kl_per_dim(i, j) = d;
        kl += d;
        lp += S(-0.5) * eps(i, j) * eps(i, j) - log_std - c;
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
      for (Index j = t * b; j < (t + 1) * b; ++j) {
        sum += tr.kl(0, j) / scale - entropy_coef * tr.scaled_entropy(0, j);
      }
      const S per_step = sum / static_cast<S>(b);
      tr.policy_per_step[static_cast<std::size_t>(t)] = per_step;
      loss += static_cast<S>(weight) * per_step;
      weight *= config_.rho;
    }
    return loss / static_cast<S>(h);
  }

  /// Step 6: ∂(policy loss)/∂θ_π of the last policy_forward into policy_grads().
  void policy_backward(const Batch<action_dim>& expert_mean, const Batch<action_dim>& expert_std,
                       Index batch_size) {
    const Trace& tr = trace_;
    const auto& out = tapes_.policy.output();
    const Index n = out.cols();
    const Index b = batch_size;
    const int h = static_cast<int>(n / b);
    const S scale = scale_.value();
    const S entropy_coef = static_cast<S>(config_.entropy_coef);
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
          d_policy_out_(i, j) = d_mu * (S(1) - mu * mu);
          d_policy_out_(action_dim + i, j) = d_log_std * config_.log_std.squash_derivative(out(action_dim + i, j));
        }
      }
      weight *= config_.rho;
    }
    policy_grads_.setZero();
    policy_.backward(policy_params_.data(), tapes_.policy, d_policy_out_, policy_grads_.data());
  }

  /// Step 7: clip the policy gradient and take the policy's Adam step (eps 1e-5).
  S apply_policy_step() {
    const S norm = nn::clip_grad_norm<S>({policy_grads_}, static_cast<S>(config_.pi_grad_clip_norm));
    nn::adam_step<S>(nn::AdamConfig{.lr = config_.pi_lr, .beta1 = config_.adam_beta1,
                                    .beta2 = config_.adam_beta2, .eps = config_.pi_adam_eps},
                     policy_adam_, policy_params_, policy_grads_);
    return norm;
  }

  /// Step 8: θ̄ ← θ̄ + τ (θ - θ̄) for every target value parameter.
  void update_target() {
    nn::polyak_update<S>(target_value_, params_.segment(value_offset, target_value_.size()),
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

  static S expert_mu(S m) noexcept { return std::isnan(m) ? S(0) : m; }
  static S expert_sigma(S s) noexcept { return std::isnan(s) ? S(1) : s; }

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
    if (train_ws_.capacity < capacity) train_ws_ = make_workspace(capacity);
  }

  template <typename Net, typename F>
  static void visit(F& f, const std::string& prefix, S* params, S* grads) {
    Net::for_each_tensor([&](const nn::TensorInfo& t) {
      f(prefix + t.name, t, params + t.offset, grads != nullptr ? grads + t.offset : nullptr);
    });
  }

  /// [z; a] in the workspace's concatenation buffer.
  auto concat(ConstRef<latent_dim> z, ConstRef<action_dim> a, Workspace& ws) const noexcept {
    const Index n = z.cols();
    BMPC_ASSERT(n <= ws.capacity, "WorldModel: batch larger than the workspace");
    auto za = ws.za.leftCols(n);
    za.topRows(latent_dim) = z;
    za.bottomRows(action_dim) = a;
    return za;
  }

  /// Mean decoded value over two members of the ensemble at `base` (all members when
  /// num_q = 2, two drawn at random otherwise).
  void ensemble_value(const S* base, ConstRef<latent_dim> z, Ref<1> v, Workspace& ws, Rng& rng,
                      std::array<Batch<num_bins>, num_q>* logits_out,
                      Eigen::Matrix<S, num_q, Eigen::Dynamic>* members_out) const noexcept {
    const Index n = z.cols();
    int first = 0, second = 1;
    if constexpr (num_q > 2) {
      first = static_cast<int>(rng.below(num_q));
      second = static_cast<int>(rng.below(num_q - 1));
      if (second >= first) ++second;
    } else {
      (void)rng;
    }
    v.setZero();
    auto logits = ws.logits.leftCols(n);
    auto member = ws.member.leftCols(n);
    for (int q = 0; q < num_q; ++q) {
      const bool used = q == first || q == second;
      if (!used && logits_out == nullptr) continue;
      value_.forward(base + q * Value::param_count, z, logits, ws.value);
      two_hot_.decode_batch(logits, member);
      if (logits_out != nullptr) (*logits_out)[q] = logits;
      if (members_out != nullptr) members_out->row(q) = member;
      if (used) v += member;
    }
    v *= S(0.5);
  }

  ModelConfig config_;
  TwoHot<num_bins> two_hot_;
  Encoder encoder_;
  Dynamics dynamics_;
  Reward reward_;
  Value value_;
  Policy policy_;
  nn::Arena<S> params_, grads_, policy_params_, policy_grads_, target_value_;
  nn::AdamState<S> encoder_adam_, rest_adam_, policy_adam_;
  RunningScale<S> scale_;
  Rng rng_;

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
