#pragma once
/// \file
/// \brief `Learner<D, S>`: what trains an inference Model (docs/algorithm.md §3, §4,
/// docs/recipes.md): gradients, the Adam states, the Polyak target of the value
/// ensemble, one running scale per policy, the learner's random stream, the tapes and
/// trace of the last update, and the update steps, each public so that tests can
/// compare every intermediate. One class serves every recipe: a V or Q ensemble (from
/// the Dims), the model-based or Q-iteration value target, imitation or max-Q policies,
/// and the termination head of episodic models. Given a thread pool, an update splits its
/// batch into shards of sequences, one per thread (docs/design.md, "The update on several
/// threads").

#include <Eigen/Core>
#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <exception>
#include <initializer_list>
#include <span>
#include <string>
#include <utility>
#include <vector>

#include "bmpc/core/error.hpp"
#include "bmpc/core/state_entry.hpp"
#include "bmpc/distributed/communicator.hpp"
#include "bmpc/distributed/thread_pool.hpp"
#include "bmpc/math/gaussian.hpp"
#include "bmpc/math/random.hpp"
#include "bmpc/math/running_scale.hpp"
#include "bmpc/model/config.hpp"
#include "bmpc/model/learner_config.hpp"
#include "bmpc/model/model.hpp"
#include "bmpc/model/policy_head.hpp"
#include "bmpc/model/training_batch.hpp"
#include "bmpc/nn/optim.hpp"

namespace bmpc {

/// Fixed randomness for one update (tests and reference comparisons); null entries are
/// drawn from the learner's generator.
template <int ActionDim, typename S>
struct UpdateNoise {
  const nn::Batch<S, ActionDim>* td = nullptr;        ///< ε of the value target's policy sample (H · size columns)
  const nn::Batch<S, ActionDim>* policy = nullptr;    ///< ε of policy A's step (H, or H + 1 for max-Q, · size)
  const nn::Batch<S, ActionDim>* policy_b = nullptr;  ///< ε of policy B's step
  const MemberPair* pair_td = nullptr;                ///< the target ensemble's pair of members
  const MemberPair* pair_pi = nullptr;                ///< the online members of a max-Q policy step
};

/// \brief Trains a Model: owns it, its gradients and optimiser states, the target
/// value ensemble and the running scales.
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
  using Value = typename ModelType::Value;              ///< z or [z, a] → value logits
  using Policy = typename ModelType::Policy;            ///< z → (μ_raw, s_raw)
  using Termination = typename ModelType::Termination;  ///< z → termination logit
  using Workspace = typename ModelType::Workspace;      ///< inference scratch
  using Noise = UpdateNoise<D.action, S>;               ///< fixed update randomness
  /// A batch of `Rows` features × samples.
  template <int Rows>
  using Batch = nn::Batch<S, Rows>;
  /// A read-only view of a batch.
  template <int Rows>
  using ConstRef = nn::ConstBatchRef<S, Rows>;

  static constexpr int action_dim = D.action;              ///< action size
  static constexpr int latent_dim = D.latent;              ///< latent size
  static constexpr int num_q = D.num_q;                    ///< value-ensemble size
  static constexpr int num_bins = D.num_bins;              ///< two-hot support points
  static constexpr int num_policies = D.num_policies;      ///< policies trained
  static constexpr bool q_value = ModelType::q_value;      ///< a Q(z, a) ensemble
  static constexpr int za_dim = ModelType::za_dim;         ///< rows of [z; a]
  static constexpr int value_input_dim = ModelType::value_input_dim;  ///< rows of a value member's input
  static constexpr Index model_param_count = ModelType::model_param_count;    ///< scalars of the model arena
  static constexpr Index policy_param_count = ModelType::policy_param_count;  ///< scalars of a policy arena

  /// What one policy step computed (time-major columns).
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
    /// The sampled action (max-Q): tanh(u) for TD-MPC2's head.
    /// \var pi_u
    /// μ_raw + σ ε, the pre-squash sample (max-Q).
    /// \var pi_eps
    /// The step's standard-normal noise ε.
    Batch<action_dim> pi_mean, pi_log_std, pi_std, kl_per_dim, pi_action, pi_u, pi_eps;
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
    Batch<1> log_prob, log_prob_c, scaled_entropy, kl, q;
    /// Unweighted loss of each step: mean_b (KL / S - c · scaled_entropy), or
    /// mean_b -(c · scaled_entropy + Q / S) for max-Q.
    std::vector<S> policy_per_step;
    /// The running scale's last update (set when the step updates the scale).
    typename RunningScale<S>::Step scale_step{};
    /// The online members of a max-Q step.
    MemberPair pair{0, 1};
  };

  /// Everything one update computed, kept for inspection (time-major columns). The
  /// policy-step fields are policy A's; policy B's are in policy_trace(1).
  struct Trace : PolicyTrace {
    // Value target (no gradient). With td_horizon N > 1, the policy and reward-logit
    // entries hold the first imagined step, td_reward and td_next_z the last one.
    Batch<latent_dim> true_zs;         ///< ẑ_0..ẑ_H = encoder(o_t)
    Batch<action_dim> td_policy_mean;  ///< tanh(μ_raw) at ẑ_t (ẑ_{t+1} for Q-iteration)
    Batch<action_dim> td_policy_std;   ///< σ there, log σ squashed into policy A's acting bounds
    Batch<action_dim> td_action;       ///< the policy sample there
    Batch<num_bins> td_reward_logits;  ///< reward logits at (ẑ_t, a) of the first imagined step (model-based)
    Batch<1> td_reward;                ///< decoded r̂(ẑ_t, a) (model-based), or the observed r_t
    Batch<latent_dim> td_next_z;       ///< dynamics(ẑ_t, a) (model-based)
    Batch<1> td_alive;                 ///< 1 − the termination mask at the bootstrap (episodic), else 1
    std::array<Batch<num_bins>, num_q> td_target_logits;        ///< each target member's logits
    Eigen::Matrix<S, num_q, Eigen::Dynamic> td_target_members;  ///< each target member's value
    Batch<1> td_target_value;          ///< the pair of target members, reduced
    MemberPair td_pair{0, 1};          ///< that pair
    Batch<1> td_targets;               ///< y_t
    // Model step.
    Batch<latent_dim> zs;              ///< z_0 = encoder(o_0), z_{t+1} = dynamics(z_t, a_t)
    Batch<za_dim> za;                  ///< [z_t, a_t], t < H
    std::vector<S> consistency_per_step;  ///< unweighted latent MSE of each step t < H
    Batch<1> reward_ce;                ///< reward cross-entropy against r_t: 1 × H · size
    Eigen::Matrix<S, num_q, Eigen::Dynamic> value_ce;  ///< value cross-entropy of each member against y_t
    Batch<1> termination_logits;       ///< the termination head at z_{t+1} (episodic)
  };

  /// Validates both configurations (throws ConfigError), allocates every arena and
  /// initialises the model from a generator seeded with `seed`, which the learner
  /// then keeps (dropout, update noise).
  Learner(const ModelConfig& model_config, const LearnerConfig& config, std::uint64_t seed)
      : config_((config.validate(), check_recipe(model_config, config), config)),
        model_(model_config),
        rng_(seed),
        target_value_(nn::Arena<S>::Zero(ModelType::value_param_count)),
        encoder_adam_(Encoder::param_count),
        rest_adam_(model_param_count - Encoder::param_count),
        termination_adam_(model_.termination_params().size()) {
    add_shard();
    for (auto& p : policies_) {
      p.adam = nn::AdamState<S>(policy_param_count);
      p.scale = RunningScale<S>(typename RunningScale<S>::Options{.tau = config_.scale_tau});
    }
    value_train_.template layer<0>().set_dropout(config_.value_dropout);
    initialize();
  }

  /// Re-initialises every model parameter (docs/algorithm.md §1.4) and resets the
  /// target, the optimisers and the running scales.
  void initialize() {
    model_.initialize(rng_, config_.value_init);
    target_value_ = model_.model_params().segment(ModelType::value_offset, ModelType::value_param_count);
    encoder_adam_.reset();
    rest_adam_.reset();
    termination_adam_.reset();
    for (auto& p : policies_) {
      p.adam.reset();
      p.scale.set_value(static_cast<S>(p.scale.options().initial));
    }
  }

  /// The model trained.
  ModelType& model() noexcept { return model_; }
  /// The model trained.
  const ModelType& model() const noexcept { return model_; }
  /// The validated configuration.
  const LearnerConfig& config() const noexcept { return config_; }
  /// Trains together with the other ranks of `comm` (not owned; docs/distributed.md):
  /// every update averages the gradients and losses over the ranks, and the running
  /// scales see every rank's values. The default is single_process().
  void set_communicator(Communicator& comm) noexcept { comm_ = &comm; }
  /// The ranks this learner trains with.
  Communicator& communicator() const noexcept { return *comm_; }
  /// Runs every update on the threads of `pool` (not owned; must outlive the learner's
  /// updates): each thread computes the value targets, losses and gradients of its shard
  /// of the batch's sequences, and the shards' gradients are summed in shard order. For a
  /// given thread count the results are the same from run to run; against one thread they
  /// differ by the order of float sums. The default is one thread.
  void set_thread_pool(ThreadPool& pool) noexcept { pool_ = &pool; }
  /// The learner's generator (initialisation, dropout, default update noise).
  Rng& rng() noexcept { return rng_; }
  /// What the last update computed (the first shard's columns in an update on several
  /// threads).
  const Trace& trace() const noexcept { return shards_[0].trace; }
  /// What the last step of policy `k` computed (policy A's is also in trace()).
  const PolicyTrace& policy_trace(int k) const noexcept {
    return k == 0 ? static_cast<const PolicyTrace&>(shards_[0].trace) : shards_[0].policy_b_trace;
  }
  /// Reward logits of the last model_forward at (z_t, a_t), t < H.
  const Batch<num_bins>& reward_logits() const noexcept { return shards_[0].tapes.reward.output(); }
  /// Value logits of member q in the last model_forward at z_t (or [z_t, a_t]), t < H.
  const Batch<num_bins>& value_logits(int q) const noexcept { return shards_[0].tapes.value[q].output(); }
  /// Outputs (μ_raw; s_raw) of policy `k`'s last step.
  const Batch<2 * D.action>& policy_outputs(int k = 0) const noexcept { return shards_[0].policy[k].tape.output(); }
  /// The running scale of policy `k`'s loss (KL for imitation, Q for max-Q).
  RunningScale<S>& scale(int k = 0) noexcept { return state(k).scale; }
  /// The running scale of policy `k`'s loss.
  const RunningScale<S>& scale(int k = 0) const noexcept { return state(k).scale; }
  /// How policy `k` learns.
  PolicyObjective objective(int k) const noexcept { return k == 0 ? config_.objective : config_.b_objective; }
  /// Whether some policy imitates the planner: plans are then stored and reanalysed.
  bool imitates() const noexcept {
    for (int k = 0; k < num_policies; ++k) {
      if (objective(k) == PolicyObjective::imitation) return true;
    }
    return false;
  }

  /// Gradients of the model arena, same layout.
  nn::Arena<S>& model_grads() noexcept { return shards_[0].grads; }
  /// Gradients of the termination head (empty unless episodic).
  nn::Arena<S>& termination_grads() noexcept { return shards_[0].termination_grads; }
  /// Gradients of policy `k`'s arena.
  nn::Arena<S>& policy_grads(int k = 0) noexcept { return shards_[0].policy[k].grads; }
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
  /// Adam state of policy `k`.
  nn::AdamState<S>& policy_adam(int k = 0) noexcept { return state(k).adam; }

  /// The learner's own state (docs/design.md, "State"): target, optimiser states,
  /// running scales and generator. The model's is visited through model().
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
    model_.for_each_tensor([&](const std::string& name, const nn::TensorInfo& t, S* p) { f(name, t, p, grad_of(p)); });
    for (int q = 0; q < num_q; ++q) {
      Value::for_each_tensor([&](const nn::TensorInfo& t) {
        f("target_value.q" + std::to_string(q) + "." + t.name, t,
          target_value_.data() + q * Value::param_count + t.offset, static_cast<S*>(nullptr));
      });
    }
  }

  /// The target ensemble's pair of members at `input` (z, or [z; a] for Q), reduced.
  void target_value(ConstRef<value_input_dim> input, nn::BatchRef<S, 1> v, Workspace& ws, Rng& rng,
                    Reduce reduce = Reduce::average) const noexcept {
    model_.ensemble_value(target_value_.data(), input, v, ws, draw_pair(num_q, rng), reduce);
  }

  // ---------------------------------------------------------------- update

  /// The full update on one batch (docs/algorithm.md §3.4, docs/recipes.md §4): value
  /// targets, model loss, clip and Adam step; the policy steps (policy A's, then B's;
  /// in pretraining only the max-Q ones) on the rollout latents; then Polyak averaging
  /// of the target. `noise` may fix the randomness. A non-finite model loss or gradient
  /// skips the whole update and changes nothing; a non-finite policy loss skips that
  /// policy's step. With a thread pool (set_thread_pool) each thread computes one shard
  /// of the batch's sequences (docs/design.md, "The update on several threads").
  UpdateInfo<S> update(const TrainingBatch<D, S>& batch, UpdatePhase phase = UpdatePhase::training,
                       Noise noise = {}) {
    check_batch(batch);
    const int h = batch.horizon;
    const Index b = batch.size;
    const Index n = Index{h} * b;
    UpdateInfo<S> info;
    // The update's randomness is drawn here, in one order whatever the shards: the value
    // targets' policy noise of every imagined step and their pair of members, then the
    // imitating policies' noise; after the model step, each max-Q policy's noise and pair.
    const int td_steps = q_value ? 1 : config_.td_horizon;
    td_eps_.resize(action_dim, td_steps * n);
    if (noise.td != nullptr) check_size("update: noise.td columns", n, noise.td->cols());
    for (int k = 0; k < td_steps; ++k) {
      if (k == 0 && noise.td != nullptr) td_eps_.leftCols(n) = *noise.td;
      else rng_.fill_normal(td_eps_.middleCols(k * n, n).data(), n * action_dim);
    }
    const MemberPair td_pair = noise.pair_td != nullptr ? *noise.pair_td : draw_pair(num_q, rng_);
    std::array<bool, num_policies> takes{}, imitates{};
    for (int k = 0; k < num_policies; ++k) {
      imitates[k] = objective(k) == PolicyObjective::imitation;
      takes[k] = !(phase == UpdatePhase::pretraining && imitates[k]);
      if (takes[k] && imitates[k]) policy_noise(k, n, noise);
      // A max-Q policy's noise is taken after the model step: its size is checked now.
      const auto* fixed = k == 0 ? noise.policy : noise.policy_b;
      if (takes[k] && !imitates[k] && fixed != nullptr) check_size("update: policy noise columns", n + b, fixed->cols());
    }

    // Every shard: value targets, model loss and gradients, and the imitating policies'
    // forward, which reads only the rollout latents from before the model step and the
    // policy's own weights, so that its running-scale values join the model's reduction.
    const int shards = prepare_shards(b);
    // One shard reads the update's own batch and noise; several read their copied slices.
    const auto batch_of = [&](const Shard& sh) -> const TrainingBatch<D, S>& { return shards == 1 ? batch : sh.batch; };
    const auto policy_eps_of = [&](const Shard& sh, int k) -> const Batch<action_dim>& {
      return shards == 1 ? *policy_eps_[k] : sh.policy_eps[k];
    };
    run_shards(shards, [&](Shard& sh) {
      if (shards > 1) {
        take_sequences(batch, sh.first, sh.size, sh.batch);
        take_columns(td_eps_, td_steps * h, b, sh.first, sh.size, sh.td_eps);
      }
      compute_td_targets(sh, batch_of(sh), shards == 1 ? td_eps_ : sh.td_eps, td_pair);
      sh.losses = model_forward(sh, batch_of(sh));
      model_backward(sh, batch_of(sh));
      for (int k = 0; k < num_policies; ++k) {
        if (!takes[k] || !imitates[k]) continue;
        if (shards > 1) take_columns(*policy_eps_[k], h, b, sh.first, sh.size, sh.policy_eps[k]);
        policy_columns(sh, sh.trace.zs.leftCols(h * sh.size), batch_of(sh).expert_mean, batch_of(sh).expert_std,
                       policy_eps_of(sh, k), k);
      }
    });
    // Σ_s weight_s · loss_s; one shard has weight 1, which is exact.
    for (int s = 0; s < shards; ++s) {
      const Shard& sh = shards_[s];
      info.model.consistency += sh.weight * sh.losses.consistency;
      info.model.reward += sh.weight * sh.losses.reward;
      info.model.value += sh.weight * sh.losses.value;
      info.model.termination += sh.weight * sh.losses.termination;
      info.model.total += sh.weight * sh.losses.total;
    }
    if (shards > 1) {
      reduce_shards(shards, [](Shard& sh) -> nn::Arena<S>& { return sh.grads; });
      if (model_.config().episodic) {
        reduce_shards(shards, [](Shard& sh) -> nn::Arena<S>& { return sh.termination_grads; });
      }
    }
    // Several ranks (docs/distributed.md): the mean of their gradients and losses, before
    // the norm, the clip and the finiteness check, so that every rank takes the same step;
    // in the same message, every rank's running-scale values of the imitating policies.
    std::array<S, 5> losses{info.model.consistency, info.model.reward, info.model.value, info.model.termination,
                            info.model.total};
    std::array<std::span<S>, num_policies> scale_values{};
    int gathers = 0;
    for (int k = 0; k < num_policies; ++k) {
      if (takes[k] && imitates[k]) scale_values[gathers++] = gather_scale_values(k, shards, b);
    }
    const std::array means{span_of(model_grads()), span_of(termination_grads()), std::span<S>(losses)};
    reduce_across_ranks(means, std::span<const std::span<S>>(scale_values.data(), gathers));
    info.model = {losses[0], losses[1], losses[2], losses[3], losses[4]};
    const S norm = nn::global_norm<S>({model_grads(), termination_grads()});
    info.model_grad_norm = norm;
    if (!std::isfinite(info.model.total) || !std::isfinite(norm)) {
      info.skipped = true;
      return info;
    }
    apply_model_step();

    // The policies' losses and gradients: imitation from the values gathered above,
    // max-Q after a forward against the post-step Q (docs/recipes.md §3.4).
    std::array<std::array<S, 4>, num_policies> stats{};  // loss, σ, entropy, KL
    for (int k = 0; k < num_policies; ++k) {
      if (!takes[k]) continue;
      if (imitates[k]) {
        trace_of(shards_[0], k).scale_step = state(k).scale.update(scale_values_[k].data(), scale_values_[k].size());
      } else if constexpr (q_value) {
        policy_noise(k, n + b, noise);
        const MemberPair pair = noise.pair_pi != nullptr ? *noise.pair_pi : draw_pair(num_q, rng_);
        run_shards(shards, [&](Shard& sh) {
          if (shards > 1) take_columns(*policy_eps_[k], h + 1, b, sh.first, sh.size, sh.policy_eps[k]);
          q_policy_columns(sh, sh.trace.zs, policy_eps_of(sh, k), pair, k);
        });
        const std::span<S> values = gather_scale_values(k, shards, b);
        reduce_across_ranks({}, std::span<const std::span<S>>(&values, 1));
        trace_of(shards_[0], k).scale_step = state(k).scale.update(values.data(), values.size());
      }
      run_shards(shards, [&](Shard& sh) {
        if (imitates[k]) {
          sh.policy_loss = policy_loss(sh, sh.size, k);
          policy_backward(sh, batch_of(sh).expert_mean, batch_of(sh).expert_std, sh.size, k);
        } else if constexpr (q_value) {
          sh.policy_loss = q_policy_loss(sh, sh.size, k);
          q_policy_backward(sh, sh.size, k);
        }
      });
      for (int s = 0; s < shards; ++s) {
        const Shard& sh = shards_[s];
        const PolicyTrace& tr = trace_of(sh, k);
        stats[k][0] += sh.weight * sh.policy_loss;
        stats[k][1] += sh.weight * tr.pi_std.mean();
        stats[k][2] += sh.weight * -tr.log_prob_c.mean();
        if (imitates[k]) stats[k][3] += sh.weight * tr.kl.mean();
      }
      if (shards > 1) reduce_shards(shards, [k](Shard& sh) -> nn::Arena<S>& { return sh.policy[k].grads; });
    }
    // Every policy's gradients and statistics, averaged over the ranks in one message.
    std::array<std::span<S>, 2 * num_policies> policy_means{};
    int parts = 0;
    for (int k = 0; k < num_policies; ++k) {
      if (!takes[k]) continue;
      policy_means[parts++] = span_of(policy_grads(k));
      policy_means[parts++] = std::span<S>(stats[k]);
    }
    if (parts > 0) reduce_across_ranks(std::span<const std::span<S>>(policy_means.data(), parts), {});
    for (int k = 0; k < num_policies; ++k) {
      if (!takes[k]) continue;
      const S loss = stats[k][0];
      const S pi_norm = nn::global_norm<S>({policy_grads(k)});
      const bool finite = std::isfinite(loss) && std::isfinite(pi_norm);
      if (finite) apply_policy_step(k);
      else info.policy_skipped = true;
      if (k == 0) {
        info.policy_loss = loss;
        info.policy_grad_norm = pi_norm;
        info.policy_updated = finite;
        info.policy_std = stats[k][1];
        info.policy_entropy = stats[k][2];
        info.kl = stats[k][3];
      } else {
        info.policy_b_loss = loss;
        info.policy_b_updated = finite;
      }
    }
    update_target();
    info.scale = state(0).scale.value();
    return info;
  }

  /// \brief Step 1: the value targets y_t, t < H, without gradient (docs/algorithm.md
  /// §3.1, docs/recipes.md §3.3), writing trace().true_zs = encoder(o_t) and td_targets.
  ///
  /// Model-based (V): y_t = Σ_{k<N} γ^k r̂_k + γ^N · mean(V̄_i, V̄_j)(z_N) along an
  /// imagined rollout from ẑ_t that samples policy A (acting bounds); `eps` is the first
  /// step's noise (the later steps' is drawn). Q-iteration: y_t = r_t + γ (1 − d_t) ·
  /// reduce(Q̄_i, Q̄_j)(ẑ_{t+1}, a′) with a′ policy A's sample at ẑ_{t+1} (noise `eps`,
  /// column t · size + b). Both use one pair of target members (`pair`, or drawn) for
  /// all t and b.
  void compute_td_targets(const TrainingBatch<D, S>& batch, const Batch<action_dim>& eps,
                          const MemberPair* pair = nullptr) {
    check_batch(batch);
    const Index n = Index{batch.horizon} * batch.size;
    check_size("compute_td_targets: eps columns", n, eps.cols());
    const int td_steps = q_value ? 1 : config_.td_horizon;
    td_eps_.resize(action_dim, td_steps * n);
    td_eps_.leftCols(n) = eps;
    for (int k = 1; k < td_steps; ++k) rng_.fill_normal(td_eps_.middleCols(k * n, n).data(), n * action_dim);
    Shard& sh = single_shard();
    compute_td_targets(sh, batch, td_eps_, pair != nullptr ? *pair : draw_pair(num_q, rng_));
  }

  /// Step 2 (docs/algorithm.md §3.2): the latent rollout and the model losses (training
  /// mode: value dropout active), against the targets of compute_td_targets; with an
  /// episodic model also the termination loss. Keeps what model_backward needs.
  ModelLosses<S> model_forward(const TrainingBatch<D, S>& batch) {
    check_batch(batch);
    BMPC_ASSERT(shards_[0].trace.td_targets.cols() == Index{batch.horizon} * batch.size,
                "model_forward: compute_td_targets first");
    return model_forward(single_shard(), batch);
  }

  /// Step 3: ∂total/∂θ of the last model_forward into model_grads() (and
  /// termination_grads()), zeroed first.
  void model_backward(const TrainingBatch<D, S>& batch) { model_backward(single_shard(), batch); }

  /// Step 4 (docs/algorithm.md §3.3): global-norm clip of all model gradients (the
  /// termination head's included), then Adam (encoder lr × scale). Returns the norm
  /// before clipping.
  S apply_model_step() {
    nn::Arena<S>& grads = model_grads();
    const S norm = nn::clip_grad_norm<S>({grads, termination_grads()}, static_cast<S>(config_.grad_clip_norm));
    const nn::AdamConfig base{.lr = config_.lr, .beta1 = config_.adam_beta1, .beta2 = config_.adam_beta2,
                              .eps = config_.adam_eps};
    nn::AdamConfig encoder = base;
    encoder.lr = config_.lr * config_.enc_lr_scale;
    const Index enc = Encoder::param_count;
    auto& params = model_.model_params();
    nn::adam_step<S>(encoder, encoder_adam_, params.head(enc), grads.head(enc));
    nn::adam_step<S>(base, rest_adam_, params.tail(model_param_count - enc), grads.tail(model_param_count - enc));
    if (model_.config().episodic) {
      nn::adam_step<S>(base, termination_adam_, model_.termination_params(), termination_grads());
    }
    return norm;
  }

  /// Step 5, imitation (docs/algorithm.md §4): the loss of policy `k` on latents `zs`
  /// (latent × H · size, detached) against the expert (NaN entries read as N(0, 1)),
  /// with policy noise `eps`. With `update_scale`, the policy's running scale first
  /// moves from the t = 0 KL values. Returns mean_t ρ^t · mean_b (KL_t / S −
  /// entropy_coef · scaled_entropy_t).
  S policy_forward(ConstRef<latent_dim> zs, const Batch<action_dim>& expert_mean, const Batch<action_dim>& expert_std,
                   const Batch<action_dim>& eps, Index batch_size, bool update_scale, int k = 0) {
    const Index n = zs.cols();
    BMPC_ASSERT(batch_size > 0 && n % batch_size == 0, "policy_forward: columns must be whole steps");
    check_size("policy_forward: expert_mean columns", n, expert_mean.cols());
    check_size("policy_forward: expert_std columns", n, expert_std.cols());
    check_size("policy_forward: eps columns", n, eps.cols());
    Shard& sh = single_shard();
    policy_columns(sh, zs, expert_mean, expert_std, eps, k);
    PolicyTrace& tr = trace_of(sh, k);
    if (update_scale) update_scale_from(k, tr.kl.data(), batch_size, tr.scale_step);
    return policy_loss(sh, batch_size, k);
  }

  /// Step 6, imitation: ∂(policy loss)/∂θ of the last policy_forward of policy `k` into
  /// policy_grads(k).
  void policy_backward(const Batch<action_dim>& expert_mean, const Batch<action_dim>& expert_std, Index batch_size,
                       int k = 0) {
    policy_backward(single_shard(), expert_mean, expert_std, batch_size, k);
  }

  /// \brief Step 5, max-Q (docs/recipes.md §3.4): the loss of policy `k` on latents `zs`
  /// (latent × steps · size, detached; all H + 1 rollout latents) with noise `eps`:
  /// a_t a policy sample at z_t, Q_t the average of one pair of online Q members (`pair`,
  /// or drawn) in training mode (dropout active) at (z_t, a_t), with the current
  /// parameters but no gradient into them. With `update_scale` the policy's running
  /// scale first moves from the t = 0 values of Q. Returns (1/steps) Σ_t ρ^t · mean_b
  /// −(entropy_coef · scaled_entropy_t + Q_t / S).
  S q_policy_forward(ConstRef<latent_dim> zs, const Batch<action_dim>& eps, Index batch_size, bool update_scale,
                     const MemberPair* pair = nullptr, int k = 0)
    requires(q_value)
  {
    const Index n = zs.cols();
    BMPC_ASSERT(batch_size > 0 && n % batch_size == 0, "q_policy_forward: columns must be whole steps");
    check_size("q_policy_forward: eps columns", n, eps.cols());
    Shard& sh = single_shard();
    q_policy_columns(sh, zs, eps, pair != nullptr ? *pair : draw_pair(num_q, rng_), k);
    PolicyTrace& tr = trace_of(sh, k);
    if (update_scale) update_scale_from(k, tr.q.data(), batch_size, tr.scale_step);
    return q_policy_loss(sh, batch_size, k);
  }

  /// Step 6, max-Q: ∂(policy loss)/∂θ of the last q_policy_forward of policy `k` into
  /// policy_grads(k). The gradient reaches the policy through the action and the scaled
  /// entropy only; nothing reaches the Q ensemble or the world model.
  void q_policy_backward(Index batch_size, int k = 0)
    requires(q_value)
  {
    q_policy_backward(single_shard(), batch_size, k);
  }

  /// Step 7: clip policy `k`'s gradient and take its Adam step (eps 1e-5). Returns the
  /// norm before clipping.
  S apply_policy_step(int k = 0) {
    nn::Arena<S>& grads = policy_grads(k);
    const S norm = nn::clip_grad_norm<S>({grads}, static_cast<S>(config_.pi_grad_clip_norm));
    nn::adam_step<S>(nn::AdamConfig{.lr = config_.pi_lr, .beta1 = config_.adam_beta1, .beta2 = config_.adam_beta2,
                                    .eps = config_.pi_adam_eps},
                     state(k).adam, model_.policy_params(k), grads);
    return norm;
  }

  /// Step 8 (docs/algorithm.md §1.4): θ̄ ← θ̄ + τ (θ - θ̄) for every target value parameter.
  void update_target() {
    nn::polyak_update<S>(target_value_,
                         model_.model_params().segment(ModelType::value_offset, ModelType::value_param_count),
                         static_cast<S>(config_.tau));
  }

  /// Throws ConfigError when `config` does not fit these sizes and `model`: the value
  /// target must match the value net (model-based for V, Q-iteration for Q), a max-Q
  /// policy needs a Q ensemble, and Q-iteration has no TD horizon.
  static void check_recipe(const ModelConfig& model, const LearnerConfig& config) {
    (void)model;
    auto fail = [](const std::string& what) { throw ConfigError("LearnerConfig: " + what); };
    if (q_value && config.value_target == ValueTarget::model_based) {
      fail("a Q(z, a) ensemble learns by Q-iteration: value_target must be q_min or q_avg");
    }
    if (!q_value && config.value_target != ValueTarget::model_based) {
      fail("a V(z) ensemble learns the model-based target: value_target must be model_based");
    }
    if (config.value_target != ValueTarget::model_based && config.td_horizon != 1) {
      fail("td_horizon applies to the model-based target only; keep it 1 for Q-iteration");
    }
    const PolicyObjective objectives[] = {config.objective, config.b_objective};
    for (int k = 0; k < num_policies; ++k) {
      if (!q_value && objectives[k] == PolicyObjective::max_q) {
        fail("a max-Q policy needs a Q(z, a) ensemble (Dims::value = ValueInput::state_action)");
      }
    }
  }

 private:
  static std::span<S> span_of(nn::Arena<S>& arena) noexcept {
    return {arena.data(), static_cast<std::size_t>(arena.size())};
  }

  // One sum over the ranks, in one message, of every span in `means` and `gathers`: the
  // spans of `means` become their mean over the ranks; those of `gathers`, which hold this
  // rank's values in its slot and zeros elsewhere, every rank's values in rank order.
  // Nothing to do for one process: the single-process update is unchanged to the bit.
  void reduce_across_ranks(std::span<const std::span<S>> means, std::span<const std::span<S>> gathers) {
    if (comm_->size() == 1) return;
    std::size_t total = 0;
    for (const auto& part : means) total += part.size();
    for (const auto& part : gathers) total += part.size();
    packed_.resize(total);
    auto at = packed_.begin();
    for (const auto& part : means) at = std::copy(part.begin(), part.end(), at);
    for (const auto& part : gathers) at = std::copy(part.begin(), part.end(), at);
    comm_->allreduce_sum(std::span<S>(packed_));
    const S ranks = static_cast<S>(comm_->size());
    auto from = packed_.cbegin();
    for (const auto& part : means) {
      for (S& v : part) v = *from++ / ranks;
    }
    for (const auto& part : gathers) {
      std::copy(from, from + static_cast<std::ptrdiff_t>(part.size()), part.begin());
      from += static_cast<std::ptrdiff_t>(part.size());
    }
  }

  // Policy k's running-scale values of this rank's batch, the t = 0 values of every shard
  // in sequence order (KL for imitation, Q for max-Q), in this rank's slot of a span of
  // size() · b values (zeros elsewhere) for reduce_across_ranks to gather.
  std::span<S> gather_scale_values(int k, int shards, Index b) {
    std::vector<S>& all = scale_values_[k];
    all.assign(static_cast<std::size_t>(b) * static_cast<std::size_t>(comm_->size()), S(0));
    S* mine = all.data() + b * comm_->rank();
    for (int s = 0; s < shards; ++s) {
      const PolicyTrace& tr = trace_of(shards_[s], k);
      const S* values = objective(k) == PolicyObjective::imitation ? tr.kl.data() : tr.q.data();
      std::copy(values, values + shards_[s].size, mine + shards_[s].first);
    }
    return std::span<S>(all);
  }

  // Moves policy k's running scale from the `n` values of a whole batch on this rank and
  // every other rank's (the public step functions).
  template <typename Step>
  void update_scale_from(int k, const S* values, Index n, Step& step) {
    std::vector<S>& all = scale_values_[k];
    all.assign(static_cast<std::size_t>(n) * static_cast<std::size_t>(comm_->size()), S(0));
    std::copy(values, values + n, all.begin() + static_cast<std::ptrdiff_t>(n) * comm_->rank());
    const std::span<S> gathered(all);
    reduce_across_ranks({}, std::span<const std::span<S>>(&gathered, 1));
    step = state(k).scale.update(all.data(), all.size());
  }

  // Policy k's noise for `n` columns: the fixed one of `noise`, or drawn.
  void policy_noise(int k, Index n, const Noise& noise) {
    const auto* fixed = k == 0 ? noise.policy : noise.policy_b;
    if (fixed != nullptr) {
      check_size("update: policy noise columns", n, fixed->cols());
      policy_eps_[k] = fixed;
      return;
    }
    Batch<action_dim>& drawn = policy_draws_[k];
    drawn.resize(action_dim, n);
    rng_.fill_normal(drawn.data(), drawn.size());
    policy_eps_[k] = &drawn;
  }

  struct Tapes {
    typename Encoder::Tape encoder;
    std::vector<typename Dynamics::Tape> dynamics;
    typename Reward::Tape reward;
    std::array<typename Value::Tape, num_q> value;
    typename Termination::Tape termination;
  };

  // One policy's optimiser and running scale.
  struct PolicyState {
    nn::AdamState<S> adam;
    RunningScale<S> scale;
  };

  // What one shard computes of a policy step.
  struct ShardPolicy {
    typename Policy::Tape tape;
    Batch<2 * D.action> d_out;
    nn::Arena<S> grads;
  };

  // One shard of an update: its sequences, its gradients and everything computed on its
  // columns (shard 0 alone serves a one-thread update and the public step functions).
  struct Shard {
    Index first = 0, size = 0;   // the sequences [first, first + size) of the batch
    S weight = 1;                // size / batch size
    TrainingBatch<D, S> batch;   // those sequences (several shards)
    Batch<action_dim> td_eps;    // their columns of the update's noise (several shards)
    std::array<Batch<action_dim>, num_policies> policy_eps;
    Rng own_rng;                 // dropout with several shards
    Rng* rng = nullptr;          // dropout: own_rng, or the learner's generator (see prepare_shards)
    std::exception_ptr error;    // what its part of an update threw
    ModelLosses<S> losses;
    S policy_loss = 0;
    nn::Arena<S> grads, termination_grads;
    std::array<ShardPolicy, num_policies> policy;
    Trace trace;
    PolicyTrace policy_b_trace;
    Tapes tapes;
    Workspace ws;
    Batch<action_dim> rollout_a;
    Batch<latent_dim> rollout_z, dz, dz_termination;
    Batch<value_input_dim> dz_value, q_input, d_q_input, d_q_member;
    Batch<za_dim> dza, dza_step;
    Batch<num_bins> d_reward_logits, d_q_logits;
    std::array<Batch<num_bins>, num_q> d_value_logits;
    std::array<typename Value::Tape, 2> q_tapes;
    Eigen::Matrix<S, 2, Eigen::Dynamic> q_members;
    nn::Arena<S> q_scratch_grads;
    Batch<1> done, d_termination;
  };

  PolicyState& state(int k) noexcept { return policies_[static_cast<std::size_t>(k)]; }
  const PolicyState& state(int k) const noexcept { return policies_[static_cast<std::size_t>(k)]; }
  static PolicyTrace& trace_of(Shard& sh, int k) noexcept {
    return k == 0 ? static_cast<PolicyTrace&>(sh.trace) : sh.policy_b_trace;
  }
  static const PolicyTrace& trace_of(const Shard& sh, int k) noexcept {
    return k == 0 ? static_cast<const PolicyTrace&>(sh.trace) : sh.policy_b_trace;
  }

  // ------------------------------------------------ the steps on one shard's columns

  // Step 1 on `sh` (see the public compute_td_targets): `eps` holds the policy noise of
  // every imagined step, step k in columns [k · n, (k + 1) · n).
  void compute_td_targets(Shard& sh, const TrainingBatch<D, S>& batch, const Batch<action_dim>& eps, MemberPair pair) {
    const Index b = batch.size;
    const Index n = Index{batch.horizon} * b;
    Trace& tr = sh.trace;
    if (sh.ws.capacity < (batch.horizon + 1) * b) sh.ws = model_.make_workspace((batch.horizon + 1) * b);
    Workspace& ws = sh.ws;
    tr.true_zs.resize(latent_dim, (batch.horizon + 1) * b);
    model_.encode(batch.obs, tr.true_zs, ws);

    const PolicyHead& head = model_.config().policy;
    tr.td_policy_mean.resize(action_dim, n);
    tr.td_policy_std.resize(action_dim, n);
    tr.td_action.resize(action_dim, n);
    tr.td_reward.resize(1, n);
    tr.td_alive.setOnes(1, n);
    tr.td_target_value.resize(1, n);
    tr.td_target_members.resize(num_q, n);
    for (auto& logits : tr.td_target_logits) logits.resize(num_bins, n);
    nn::BatchRef<S, action_dim> mean_ref(tr.td_policy_mean), std_ref(tr.td_policy_std);
    const S gamma = static_cast<S>(model_.discount());
    tr.td_pair = pair;

    if constexpr (q_value) {
      // Q-iteration (3a): bootstrap from the next observation's encoding and the observed reward.
      const auto z_next = tr.true_zs.middleCols(b, n);
      model_.sample_policy(z_next, eps.leftCols(n), head.kind, head.log_std, tr.td_action, ws, &mean_ref, &std_ref, 0);
      const Reduce reduce = config_.value_target == ValueTarget::q_min ? Reduce::minimum : Reduce::average;
      model_.ensemble_value(target_value_.data(), model_.concat(z_next, tr.td_action, ws), tr.td_target_value, ws,
                            tr.td_pair, reduce, &tr.td_target_logits, &tr.td_target_members);
      tr.td_reward = batch.reward;
      if (model_.config().episodic) tr.td_alive = (S(1) - batch.terminated.array()).matrix();
      tr.td_targets = (tr.td_reward.array() + gamma * tr.td_alive.array() * tr.td_target_value.array()).matrix();
    } else {
      // Model-based (3b): an imagined rollout through policy A, the learned reward and dynamics.
      tr.td_next_z.resize(latent_dim, n);
      tr.td_targets.setZero(1, n);
      sh.rollout_z = tr.true_zs.leftCols(n);
      sh.rollout_a.resize(action_dim, n);
      sh.done.resize(1, n);
      double discount = 1.0;
      for (int k = 0; k < config_.td_horizon; ++k) {
        model_.sample_policy(sh.rollout_z, eps.middleCols(k * n, n), head.kind, head.log_std, sh.rollout_a, ws,
                             k == 0 ? &mean_ref : nullptr, k == 0 ? &std_ref : nullptr, 0);
        model_.reward(sh.rollout_z, sh.rollout_a, tr.td_reward, ws);
        if (k == 0) {
          tr.td_action = sh.rollout_a;
          tr.td_reward_logits = ws.logits.leftCols(n);
        }
        if (model_.config().episodic) tr.td_reward.array() *= tr.td_alive.array();
        tr.td_targets += static_cast<S>(discount) * tr.td_reward;
        model_.next(sh.rollout_z, sh.rollout_a, tr.td_next_z, ws);
        sh.rollout_z = tr.td_next_z;
        if (model_.config().episodic) {
          // After a predicted termination of the imagined transition nothing more counts.
          model_.termination(sh.rollout_z, sh.done, ws);
          tr.td_alive.array() *= S(1) - sh.done.array();
        }
        discount *= model_.discount();
      }
      model_.ensemble_value(target_value_.data(), sh.rollout_z, tr.td_target_value, ws, tr.td_pair, Reduce::average,
                            &tr.td_target_logits, &tr.td_target_members);
      if (model_.config().episodic) tr.td_target_value.array() *= tr.td_alive.array();
      tr.td_targets += static_cast<S>(discount) * tr.td_target_value;
    }
  }

  // Step 2 on `sh`.
  ModelLosses<S> model_forward(Shard& sh, const TrainingBatch<D, S>& batch) {
    const int h = batch.horizon;
    const Index b = batch.size;
    const Index n = Index{h} * b;
    Trace& tr = sh.trace;
    Tapes& tapes = sh.tapes;
    Rng& rng = *sh.rng;
    const S* params = model_.model_params().data();
    tr.zs.resize(latent_dim, (h + 1) * b);
    tr.za.resize(za_dim, n);
    tapes.dynamics.resize(static_cast<std::size_t>(h));
    tr.zs.leftCols(b) = model_.encoder().forward_train(params + ModelType::encoder_offset, batch.obs.leftCols(b),
                                                        tapes.encoder, rng);
    for (int t = 0; t < h; ++t) {
      tr.za.middleCols(t * b, b).topRows(latent_dim) = tr.zs.middleCols(t * b, b);
      tr.za.middleCols(t * b, b).bottomRows(action_dim) = batch.action.middleCols(t * b, b);
      tr.zs.middleCols((t + 1) * b, b) =
          model_.dynamics().forward_train(params + ModelType::dynamics_offset, tr.za.middleCols(t * b, b),
                                          tapes.dynamics[static_cast<std::size_t>(t)], rng);
    }
    const auto& reward_logits =
        model_.reward_net().forward_train(params + ModelType::reward_offset, tr.za, tapes.reward, rng);
    for (int q = 0; q < num_q; ++q) {
      if constexpr (q_value) {
        value_train_.forward_train(model_.value_params(q), tr.za, tapes.value[q], rng);
      } else {
        value_train_.forward_train(model_.value_params(q), tr.zs.leftCols(n), tapes.value[q], rng);
      }
    }

    const TwoHot<num_bins>& two_hot = model_.two_hot();
    ModelLosses<S> losses;
    tr.consistency_per_step.assign(static_cast<std::size_t>(h), S(0));
    tr.reward_ce.resize(1, n);
    tr.value_ce.resize(num_q, n);
    sh.d_reward_logits.resize(num_bins, n);
    for (int q = 0; q < num_q; ++q) sh.d_value_logits[q].resize(num_bins, n);
    double weight = 1.0;
    for (int t = 0; t < h; ++t) {
      const S consistency =
          (tr.zs.middleCols((t + 1) * b, b) - tr.true_zs.middleCols((t + 1) * b, b)).squaredNorm() /
          static_cast<S>(latent_dim * b);
      tr.consistency_per_step[static_cast<std::size_t>(t)] = consistency;
      S reward_sum = 0, value_sum = 0;
      for (Index j = t * b; j < (t + 1) * b; ++j) {
        auto grad = sh.d_reward_logits.col(j);
        tr.reward_ce(0, j) = two_hot.cross_entropy(reward_logits.col(j), batch.reward(0, j), &grad);
        reward_sum += tr.reward_ce(0, j);
        for (int q = 0; q < num_q; ++q) {
          auto vgrad = sh.d_value_logits[q].col(j);
          tr.value_ce(q, j) = two_hot.cross_entropy(tapes.value[q].output().col(j), tr.td_targets(0, j), &vgrad);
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
    if (model_.config().episodic) {
      // Binary cross-entropy with logits of the head at z_1..z_H against d_0..d_{H-1},
      // averaged over H · B, no ρ weights (docs/algorithm.md §8).
      tr.termination_logits = model_.termination_net().forward_train(
          model_.termination_params().data(), tr.zs.middleCols(b, n), tapes.termination, rng);
      sh.d_termination.resize(1, n);
      S sum = 0;
      for (Index j = 0; j < n; ++j) {
        const S x = tr.termination_logits(0, j), d = batch.terminated(0, j);
        sum += std::max(x, S(0)) - x * d + std::log1p(std::exp(-std::abs(x)));
        sh.d_termination(0, j) = S(1) / (S(1) + std::exp(-x)) - d;
      }
      losses.termination = sum / static_cast<S>(n);
      losses.total += static_cast<S>(config_.termination_coef) * losses.termination;
    }
    return losses;
  }

  // Step 3 on `sh`: into its gradient arenas.
  void model_backward(Shard& sh, const TrainingBatch<D, S>& batch) {
    const int h = batch.horizon;
    const Index b = batch.size;
    const Index n = Index{h} * b;
    Trace& tr = sh.trace;
    Tapes& tapes = sh.tapes;
    const S* params = model_.model_params().data();
    S* grads = sh.grads.data();
    sh.grads.setZero();
    sh.termination_grads.setZero();
    sh.dz.setZero(latent_dim, (h + 1) * b);
    sh.dza.resize(za_dim, n);

    // Per-column weights ρ^t · coef / (H · B [· num_q]) of the cross-entropy gradients.
    double weight = 1.0;
    for (int t = 0; t < h; ++t) {
      const S wr = static_cast<S>(config_.reward_coef * weight / (h * b));
      const S wv = static_cast<S>(config_.value_coef * weight / (h * b * num_q));
      sh.d_reward_logits.middleCols(t * b, b) *= wr;
      for (int q = 0; q < num_q; ++q) sh.d_value_logits[q].middleCols(t * b, b) *= wv;
      const S wc = static_cast<S>(config_.consistency_coef * weight * 2.0 / (h * b * latent_dim));
      sh.dz.middleCols((t + 1) * b, b) +=
          wc * (tr.zs.middleCols((t + 1) * b, b) - tr.true_zs.middleCols((t + 1) * b, b));
      weight *= config_.rho;
    }
    model_.reward_net().backward(params + ModelType::reward_offset, tapes.reward, sh.d_reward_logits,
                                 grads + ModelType::reward_offset, sh.dza);
    sh.dz.leftCols(n) += sh.dza.topRows(latent_dim);
    sh.dz_value.resize(value_input_dim, n);
    for (int q = 0; q < num_q; ++q) {
      const Index at = ModelType::value_offset + q * Value::param_count;
      value_train_.backward(params + at, tapes.value[q], sh.d_value_logits[q], grads + at, sh.dz_value);
      sh.dz.leftCols(n) += sh.dz_value.topRows(latent_dim);  // the buffer actions of [z, a] are data
    }
    if (model_.config().episodic) {
      sh.d_termination *= static_cast<S>(config_.termination_coef / static_cast<double>(n));
      sh.dz_termination.resize(latent_dim, n);
      model_.termination_net().backward(model_.termination_params().data(), tapes.termination, sh.d_termination,
                                        sh.termination_grads.data(), sh.dz_termination);
      sh.dz.middleCols(b, n) += sh.dz_termination;
    }
    sh.dza_step.resize(za_dim, b);
    for (int t = h - 1; t >= 0; --t) {
      model_.dynamics().backward(params + ModelType::dynamics_offset, tapes.dynamics[static_cast<std::size_t>(t)],
                                 sh.dz.middleCols((t + 1) * b, b), grads + ModelType::dynamics_offset, sh.dza_step);
      sh.dz.middleCols(t * b, b) += sh.dza_step.topRows(latent_dim);
    }
    model_.encoder().backward(params + ModelType::encoder_offset, tapes.encoder, sh.dz.leftCols(b),
                              grads + ModelType::encoder_offset);
  }

  // Step 5 of imitation on `sh`, up to the running scale: the policy's outputs and every
  // column's KL, log-probability and scaled entropy.
  void policy_columns(Shard& sh, ConstRef<latent_dim> zs, const Batch<action_dim>& expert_mean,
                      const Batch<action_dim>& expert_std, const Batch<action_dim>& eps, int k) {
    const Index n = zs.cols();
    PolicyTrace& tr = trace_of(sh, k);
    const PolicyHead& head = model_.config().head(k);
    const auto& out = model_.policy_net().forward_train(model_.policy_params(k).data(), zs, sh.policy[k].tape, *sh.rng);
    tr.pi_eps = eps;
    tr.pi_mean.resize(action_dim, n);
    tr.pi_log_std.resize(action_dim, n);
    tr.pi_std.resize(action_dim, n);
    tr.kl_per_dim.resize(action_dim, n);
    tr.pi_action.resize(action_dim, n);
    tr.log_prob.resize(1, n);
    tr.log_prob_c.resize(1, n);
    tr.scaled_entropy.resize(1, n);
    tr.kl.resize(1, n);
    for (Index j = 0; j < n; ++j) {
      S lp = 0, correction = 0, kl = 0;
      for (int i = 0; i < action_dim; ++i) {
        const S mu = policy_head::mean(out(i, j));
        const S log_std = head.log_std.squash(out(action_dim + i, j));
        const S sigma = std::exp(log_std);
        tr.pi_mean(i, j) = mu;
        tr.pi_log_std(i, j) = log_std;
        tr.pi_std(i, j) = sigma;
        tr.pi_action(i, j) = policy_head::action(head.kind, out(i, j), sigma, eps(i, j));
        if (head.kind == HeadKind::tdmpc2) correction += policy_head::tanh_correction(tr.pi_action(i, j));
        const S d = kl_normal(mu, log_std, expert_mu(expert_mean(i, j)), expert_sigma(expert_std(i, j)));
        tr.kl_per_dim(i, j) = d;
        kl += d;
        lp += policy_head::log_prob_term(eps(i, j), log_std);
      }
      tr.kl(0, j) = kl / static_cast<S>(action_dim);
      tr.log_prob(0, j) = lp;
      tr.log_prob_c(0, j) = lp + correction;
      tr.scaled_entropy(0, j) = head.kind == HeadKind::bmpc ? scaled_entropy(lp, action_dim)
                                                            : scaled_entropy(lp + correction, lp, action_dim);
    }
  }

  // Step 5 of imitation on `sh`, after the running scale: the loss of its columns.
  S policy_loss(Shard& sh, Index b, int k) {
    PolicyTrace& tr = trace_of(sh, k);
    const int h = static_cast<int>(tr.kl.cols() / b);
    const S scale = state(k).scale.value();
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

  // Step 6 of imitation on `sh`.
  void policy_backward(Shard& sh, const Batch<action_dim>& expert_mean, const Batch<action_dim>& expert_std,
                       Index batch_size, int k) {
    ShardPolicy& p = sh.policy[k];
    const PolicyTrace& tr = trace_of(sh, k);
    const PolicyHead& head = model_.config().head(k);
    const auto& out = p.tape.output();
    const Index n = out.cols();
    const Index b = batch_size;
    const int h = static_cast<int>(n / b);
    const S scale = state(k).scale.value();
    const S entropy_coef = static_cast<S>(config_.entropy_coef);
    p.d_out.resize(2 * action_dim, n);
    double weight = 1.0;
    for (int t = 0; t < h; ++t) {
      const S w = static_cast<S>(weight / (h * b));
      const S d_kl = w / (static_cast<S>(action_dim) * scale);  // ∂loss/∂KL_i
      const S d_entropy = -entropy_coef * w;                    // ∂loss/∂scaled_entropy
      for (Index j = t * b; j < (t + 1) * b; ++j) {
        for (int i = 0; i < action_dim; ++i) {
          const S mu = tr.pi_mean(i, j);
          const S sigma_e = expert_sigma(expert_std(i, j));
          const S d_mu = d_kl * kl_normal_grad_mu(mu, expert_mu(expert_mean(i, j)), sigma_e);
          S d_mu_raw = d_mu * policy_head::mean_derivative(mu);
          S d_log_std = d_kl * kl_normal_grad_log_std(tr.pi_log_std(i, j), sigma_e);
          entropy_gradient(head.kind, tr, j, i, d_entropy, d_mu_raw, d_log_std);
          p.d_out(i, j) = d_mu_raw;
          p.d_out(action_dim + i, j) = d_log_std * head.log_std.squash_derivative(out(action_dim + i, j));
        }
      }
      weight *= config_.rho;
    }
    p.grads.setZero();
    model_.policy_net().backward(model_.policy_params(k).data(), p.tape, p.d_out, p.grads.data());
  }

  // Step 5 of max-Q on `sh`, up to the running scale: the policy's samples and the
  // pair's Q at each column.
  void q_policy_columns(Shard& sh, ConstRef<latent_dim> zs, const Batch<action_dim>& eps, MemberPair pair, int k)
    requires(q_value)
  {
    const Index n = zs.cols();
    PolicyTrace& tr = trace_of(sh, k);
    const PolicyHead& head = model_.config().head(k);
    const auto& out = model_.policy_net().forward_train(model_.policy_params(k).data(), zs, sh.policy[k].tape, *sh.rng);
    tr.pi_eps = eps;
    tr.pi_mean.resize(action_dim, n);
    tr.pi_log_std.resize(action_dim, n);
    tr.pi_std.resize(action_dim, n);
    tr.pi_action.resize(action_dim, n);
    tr.pi_u.resize(action_dim, n);
    tr.log_prob.resize(1, n);
    tr.log_prob_c.resize(1, n);
    tr.scaled_entropy.resize(1, n);
    for (Index j = 0; j < n; ++j) {
      S lp = 0, correction = 0;
      for (int i = 0; i < action_dim; ++i) {
        const S log_std = head.log_std.squash(out(action_dim + i, j));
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
      tr.scaled_entropy(0, j) = head.kind == HeadKind::bmpc ? scaled_entropy(lp, action_dim)
                                                            : scaled_entropy(lp + correction, lp, action_dim);
    }
    // Q at (z_t, a_t) of the pair, in training mode, post-step parameters.
    tr.pair = pair;
    sh.q_input.resize(value_input_dim, n);
    sh.q_input.topRows(latent_dim) = zs;
    sh.q_input.bottomRows(action_dim) = tr.pi_action;
    tr.q.setZero(1, n);
    sh.q_members.resize(2, n);
    for (int m = 0; m < 2; ++m) {
      const auto& logits =
          value_train_.forward_train(model_.value_params(tr.pair[m]), sh.q_input, sh.q_tapes[m], *sh.rng);
      model_.two_hot().decode_batch(logits, sh.q_members.row(m));
    }
    tr.q = S(0.5) * (sh.q_members.row(0) + sh.q_members.row(1));
  }

  // Step 5 of max-Q on `sh`, after the running scale: the loss of its columns.
  S q_policy_loss(Shard& sh, Index b, int k)
    requires(q_value)
  {
    PolicyTrace& tr = trace_of(sh, k);
    const int steps = static_cast<int>(tr.q.cols() / b);
    const S scale = state(k).scale.value();
    const S entropy_coef = static_cast<S>(config_.entropy_coef);
    tr.policy_per_step.assign(static_cast<std::size_t>(steps), S(0));
    S loss = 0;
    double weight = 1.0;
    for (int t = 0; t < steps; ++t) {
      S sum = 0;
      for (Index j = t * b; j < (t + 1) * b; ++j) sum += -(entropy_coef * tr.scaled_entropy(0, j) + tr.q(0, j) / scale);
      const S per_step = sum / static_cast<S>(b);
      tr.policy_per_step[static_cast<std::size_t>(t)] = per_step;
      loss += static_cast<S>(weight) * per_step;
      weight *= config_.rho;
    }
    return loss / static_cast<S>(steps);
  }

  // Step 6 of max-Q on `sh`.
  void q_policy_backward(Shard& sh, Index batch_size, int k)
    requires(q_value)
  {
    ShardPolicy& p = sh.policy[k];
    const PolicyTrace& tr = trace_of(sh, k);
    const PolicyHead& head = model_.config().head(k);
    const auto& out = p.tape.output();
    const Index n = out.cols();
    const Index b = batch_size;
    const int steps = static_cast<int>(n / b);
    const S scale = state(k).scale.value();
    const S entropy_coef = static_cast<S>(config_.entropy_coef);
    // ∂loss/∂Q_t of each column, halved for each member of the pair.
    sh.d_q_logits.resize(num_bins, n);
    sh.d_q_input.setZero(value_input_dim, n);
    sh.q_scratch_grads.resize(Value::param_count);
    sh.d_q_member.resize(value_input_dim, n);
    for (int m = 0; m < 2; ++m) {
      const auto& logits = sh.q_tapes[m].output();
      double weight = 1.0;
      for (int t = 0; t < steps; ++t) {
        const S d_q = -static_cast<S>(weight / (steps * b)) / scale;
        for (Index j = t * b; j < (t + 1) * b; ++j) {
          auto g = sh.d_q_logits.col(j);
          model_.two_hot().decode_gradient(logits.col(j), g);
          g *= S(0.5) * d_q;
        }
        weight *= config_.rho;
      }
      sh.q_scratch_grads.setZero();  // the detached view: parameter gradients are discarded
      value_train_.backward(model_.value_params(tr.pair[m]), sh.q_tapes[m], sh.d_q_logits, sh.q_scratch_grads.data(),
                            sh.d_q_member);
      sh.d_q_input += sh.d_q_member;
    }
    p.d_out.resize(2 * action_dim, n);
    double weight = 1.0;
    for (int t = 0; t < steps; ++t) {
      const S d_entropy = -entropy_coef * static_cast<S>(weight / (steps * b));  // ∂loss/∂scaled_entropy
      for (Index j = t * b; j < (t + 1) * b; ++j) {
        for (int i = 0; i < action_dim; ++i) {
          const S da = sh.d_q_input(latent_dim + i, j);
          const S a = tr.pi_action(i, j), sigma = tr.pi_std(i, j), eps_i = tr.pi_eps(i, j);
          S d_mu_raw = 0, d_log_std = 0;
          if (head.kind == HeadKind::tdmpc2) {
            const S du = da * (S(1) - a * a);  // a = tanh(u), u = μ_raw + σ ε
            d_mu_raw = du;
            d_log_std = du * sigma * eps_i;
          } else {
            const S m = tr.pi_mean(i, j), pre = m + sigma * eps_i;
            const S inside = pre >= S(-1) && pre <= S(1) ? S(1) : S(0);  // the clamp's gradient
            d_mu_raw = da * inside * policy_head::mean_derivative(m);
            d_log_std = da * inside * sigma * eps_i;
          }
          entropy_gradient(head.kind, tr, j, i, d_entropy, d_mu_raw, d_log_std);
          p.d_out(i, j) = d_mu_raw;
          p.d_out(action_dim + i, j) = d_log_std * head.log_std.squash_derivative(out(action_dim + i, j));
        }
      }
      weight *= config_.rho;
    }
    p.grads.setZero();
    model_.policy_net().backward(model_.policy_params(k).data(), p.tape, p.d_out, p.grads.data());
  }

  // ------------------------------------------------------------------- shards

  // The shards of an update of `b` sequences: one per thread of the pool, at most one per
  // sequence. Shard s holds sequences [first, first + size), weight size / b. With several
  // shards and value dropout, each shard draws its masks from its own generator, seeded
  // here from the learner's (without dropout the learner's stream is the one-thread one).
  int prepare_shards(Index b) {
    const int shards = pool_ == nullptr ? 1 : static_cast<int>(std::min<Index>(pool_->size(), b));
    while (static_cast<int>(shards_.size()) < shards) add_shard();
    for (int s = 0; s < shards; ++s) {
      Shard& sh = shards_[s];
      sh.first = b * s / shards;
      sh.size = b * (s + 1) / shards - sh.first;
      sh.weight = static_cast<S>(static_cast<double>(sh.size) / static_cast<double>(b));
      if (shards == 1 || config_.value_dropout == 0.0) {
        sh.rng = &rng_;  // drawn from only with dropout, so never by two threads at once
      } else {
        sh.own_rng.seed(rng_());
        sh.rng = &sh.own_rng;
      }
    }
    return shards;
  }

  // Shard 0 as the whole batch: the public step functions.
  Shard& single_shard() noexcept {
    shards_[0].rng = &rng_;
    return shards_[0];
  }

  void add_shard() {
    Shard& sh = shards_.emplace_back();
    sh.grads = nn::Arena<S>::Zero(model_param_count);
    sh.termination_grads = nn::Arena<S>::Zero(model_.termination_params().size());
    for (auto& p : sh.policy) p.grads = nn::Arena<S>::Zero(policy_param_count);
  }

  // f(shard) for the first `shards` shards, on the pool's threads when there are several;
  // an exception of a shard (an allocation on the first update) reaches the caller.
  template <typename F>
  void run_shards(int shards, F&& f) {
    if (shards == 1) {
      f(shards_[0]);
      return;
    }
    auto each = [&](int s) {
      if (s >= shards) return;
      Shard& sh = shards_[static_cast<std::size_t>(s)];
      try {
        f(sh);
      } catch (...) {
        sh.error = std::current_exception();
      }
    };
    pool_->run(each);
    for (int s = 0; s < shards; ++s) {
      if (std::exception_ptr e = std::exchange(shards_[static_cast<std::size_t>(s)].error, nullptr)) {
        std::rethrow_exception(e);
      }
    }
  }

  // Shard 0's arena (picked by `arena`) becomes Σ_s weight_s · arena_s, added in shard
  // order; the threads split the parameters, so the result does not depend on them.
  template <typename Pick>
  void reduce_shards(int shards, Pick arena) {
    S* total = arena(shards_[0]).data();
    const Index size = arena(shards_[0]).size();
    auto part = [&](int t) {
      const int threads = pool_->size();
      const Index begin = size * t / threads, end = size * (t + 1) / threads;
      for (Index i = begin; i < end; ++i) total[i] *= shards_[0].weight;
      for (int s = 1; s < shards; ++s) {
        const S w = shards_[static_cast<std::size_t>(s)].weight;
        const S* g = arena(shards_[static_cast<std::size_t>(s)]).data();
        for (Index i = begin; i < end; ++i) total[i] += w * g[i];
      }
    };
    pool_->run(part);
  }

  // Columns t · stride + [first, first + count) of a time-major batch, for every step t,
  // into `to` (resized to steps · count columns).
  template <typename M>
  static void take_columns(const M& from, Index steps, Index stride, Index first, Index count, M& to) {
    to.resize(from.rows(), steps * count);
    for (Index t = 0; t < steps; ++t) to.middleCols(t * count, count) = from.middleCols(t * stride + first, count);
  }

  // The sequences [first, first + count) of `from`, as a batch of their own.
  static void take_sequences(const TrainingBatch<D, S>& from, Index first, Index count, TrainingBatch<D, S>& to) {
    const int h = from.horizon;
    to.horizon = h;
    to.size = count;
    take_columns(from.obs, h + 1, from.size, first, count, to.obs);
    take_columns(from.action, h, from.size, first, count, to.action);
    take_columns(from.reward, h, from.size, first, count, to.reward);
    if (from.terminated.cols() == Index{h} * from.size) take_columns(from.terminated, h, from.size, first, count, to.terminated);
    take_columns(from.expert_mean, h, from.size, first, count, to.expert_mean);
    take_columns(from.expert_std, h, from.size, first, count, to.expert_std);
  }


  // Adds the scaled entropy's gradient (weight `d_entropy`) to one action dimension's
  // ∂/∂μ_raw and ∂/∂log σ: for BMPC's head A · lp (lp + 2ε)/(lp + ε)² on log σ; for
  // TD-MPC2's the exact derivative of -lpc · A · lpg / (lpc + ε) through both
  // log-probabilities (docs/recipes.md §3.2).
  void entropy_gradient(HeadKind kind, const PolicyTrace& tr, Index j, int i, S d_entropy, S& d_mu_raw,
                        S& d_log_std) const noexcept {
    const S lpg = tr.log_prob(0, j);
    if (kind == HeadKind::bmpc) {
      d_log_std += d_entropy * scaled_entropy_grad_log_std(lpg, action_dim);
      return;
    }
    const S lpc = tr.log_prob_c(0, j);
    const S dc = d_entropy * scaled_entropy_grad_c(lpc, lpg, action_dim);
    const S dg = d_entropy * scaled_entropy_grad_g(lpc, action_dim);
    const S sigma = tr.pi_std(i, j), eps = tr.pi_eps(i, j);
    const S c = policy_head::tanh_correction_derivative(tr.pi_action(i, j));  // ∂lpc/∂u_i
    // lpg: ∂/∂log σ_i = -1. lpc = lpg + Σ correction(tanh(u)): ∂/∂log σ_i = -1 + c σ ε, ∂/∂μ_raw_i = c.
    d_log_std += -dg + dc * (S(-1) + c * sigma * eps);
    d_mu_raw += dc * c;
  }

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
    if (self.model_.config().episodic) {
      adam(self.termination_adam_, "learner.adam.termination.m", "learner.adam.termination.v",
           "learner.adam.termination.step");
    }
    adam(self.policies_[0].adam, "learner.adam.policy.m", "learner.adam.policy.v", "learner.adam.policy.step");
    v.tensor("learner.scale", state::one(self.policies_[0].scale.storage()), Check::positive, Kind::trainable);
    if constexpr (num_policies == 2) {
      adam(self.policies_[1].adam, "learner.adam.policy_b.m", "learner.adam.policy_b.v", "learner.adam.policy_b.step");
      v.tensor("learner.scale_b", state::one(self.policies_[1].scale.storage()), Check::positive, Kind::trainable);
    }
    v.generator("learner.rng", self.rng_);
  }

  // The gradient of the parameter at `p`, found by the arena that holds it.
  S* grad_of(const S* p) noexcept {
    auto inside = [p](const nn::Arena<S>& a) { return a.size() > 0 && p >= a.data() && p < a.data() + a.size(); };
    if (inside(model_.model_params())) return model_grads().data() + (p - model_.model_params().data());
    if (inside(model_.termination_params())) {
      return termination_grads().data() + (p - model_.termination_params().data());
    }
    for (int k = 0; k < num_policies; ++k) {
      if (inside(model_.policy_params(k))) return policy_grads(k).data() + (p - model_.policy_params(k).data());
    }
    return nullptr;
  }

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
    if (model_.config().episodic) check_size("TrainingBatch.terminated columns", n, batch.terminated.cols());
  }

  LearnerConfig config_;
  ModelType model_;
  Value value_train_;  // the value net's structure with the training dropout
  Rng rng_;
  Communicator* comm_ = &single_process();
  ThreadPool* pool_ = nullptr;
  std::vector<S> packed_;  // the spans of one reduction across the ranks
  nn::Arena<S> target_value_;
  nn::AdamState<S> encoder_adam_, rest_adam_, termination_adam_;
  std::array<PolicyState, num_policies> policies_;

  // Training scratch (grows on the first update, then reused).
  std::vector<Shard> shards_;
  Batch<action_dim> td_eps_;
  std::array<Batch<action_dim>, num_policies> policy_draws_;     // each policy's drawn noise
  std::array<const Batch<action_dim>*, num_policies> policy_eps_{};  // its noise: drawn or fixed
  std::array<std::vector<S>, num_policies> scale_values_;  // its running-scale values, every rank's
};

}  // namespace bmpc
