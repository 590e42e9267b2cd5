#pragma once
/// \file
/// \brief `Learner<D, S>`: what trains an inference Model (docs/algorithm.md §3, §4,
/// docs/recipes.md). It owns the model, the Adam states, the Polyak target of the value
/// ensemble, one running scale per policy and its random stream, and composes the update
/// from its terms: the value target (learn/td_target.hpp), the model loss
/// (learn/model_loss.hpp) and each policy's objective, imitation (learn/imitation.hpp)
/// or max-Q (learn/max_q.hpp). The batch is split over the threads of a pool
/// (learn/shards.hpp) and averaged over the ranks of a Communicator, the two injected
/// seams of an update. Every step is public, so that tests can compare every intermediate.

#include <Eigen/Core>
#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <initializer_list>
#include <span>
#include <string>
#include <type_traits>
#include <vector>

#include "bmpc/core/error.hpp"
#include "bmpc/core/state_entry.hpp"
#include "bmpc/distributed/communicator.hpp"
#include "bmpc/distributed/thread_pool.hpp"
#include "bmpc/learn/config.hpp"
#include "bmpc/learn/imitation.hpp"
#include "bmpc/learn/max_q.hpp"
#include "bmpc/learn/model_loss.hpp"
#include "bmpc/learn/policy_sample.hpp"
#include "bmpc/learn/shards.hpp"
#include "bmpc/learn/td_target.hpp"
#include "bmpc/math/random.hpp"
#include "bmpc/math/running_scale.hpp"
#include "bmpc/model/model.hpp"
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
  using TdTerm = learn::TdTarget<D, S>;                 ///< the value target
  using ModelTerm = learn::ModelLoss<D, S>;             ///< the model loss
  using ImitationTerm = learn::Imitation<D, S>;         ///< the imitation objective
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
  using PolicyTrace = learn::PolicyTrace<action_dim, S>;
  /// Everything one update computed, kept for inspection: the value target's, the model
  /// loss's and policy A's step (policy B's is policy_trace(1)).
  struct Trace : PolicyTrace, TdTerm::Trace, ModelTerm::Trace {};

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
    size_shard(shards_.add());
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
  void set_thread_pool(ThreadPool& pool) noexcept { shards_.set_pool(&pool); }
  /// The learner's generator (initialisation, dropout, default update noise).
  Rng& rng() noexcept { return rng_; }
  /// What the last update computed (the first shard's columns in an update on several
  /// threads).
  const Trace& trace() const noexcept { return shards_[0].trace; }
  /// What the last step of policy `k` computed (policy A's is also in trace()).
  const PolicyTrace& policy_trace(int k) const noexcept { return trace_of(shards_[0], k); }
  /// Reward logits of the last model_forward at (z_t, a_t), t < H.
  const Batch<num_bins>& reward_logits() const noexcept { return shards_[0].model.tapes.reward.output(); }
  /// Value logits of member q in the last model_forward at z_t (or [z_t, a_t]), t < H.
  const Batch<num_bins>& value_logits(int q) const noexcept { return shards_[0].model.tapes.value[q].output(); }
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

  /// The full update on one batch (docs/algorithm.md §3.4, docs/recipes.md §4): value
  /// targets, model loss, clip and Adam step; the policy steps (policy A's, then B's;
  /// in pretraining only the max-Q ones) on the rollout latents; then Polyak averaging
  /// of the target. `noise` may fix the randomness. A non-finite model loss or gradient
  /// skips the whole update and changes nothing; a non-finite policy loss skips that
  /// policy's step. With a thread pool (set_thread_pool) each thread computes one shard
  /// of the batch's sequences (docs/design.md, "The update on several threads").
  UpdateInfo<S> update(const TrainingBatch<D, S>& batch, UpdatePhase phase = UpdatePhase::training,
                       Noise noise = {});

  /// \brief Step 1: the value targets y_t, t < H, without gradient (learn::TdTarget),
  /// writing trace().true_zs and trace().td_targets. `eps` is the first imagined step's
  /// policy noise (column t · size + b; the later steps' is drawn); one pair of target
  /// members (`pair`, or drawn) serves all columns.
  void compute_td_targets(const TrainingBatch<D, S>& batch, const Batch<action_dim>& eps,
                          const MemberPair* pair = nullptr) {
    check_batch(batch);
    const Index n = Index{batch.horizon} * batch.size;
    check_size("compute_td_targets: eps columns", n, eps.cols());
    const int steps = TdTerm::steps(config_);
    td_eps_.resize(action_dim, steps * n);
    td_eps_.leftCols(n) = eps;
    for (int k = 1; k < steps; ++k) rng_.fill_normal(td_eps_.middleCols(k * n, n).data(), n * action_dim);
    td_targets_on(shards_.single(rng_), batch, td_eps_, pair != nullptr ? *pair : draw_pair(num_q, rng_));
  }

  /// Step 2 (learn::ModelLoss): the latent rollout and the model losses against the
  /// targets of compute_td_targets. Keeps what model_backward needs.
  ModelLosses<S> model_forward(const TrainingBatch<D, S>& batch) {
    check_batch(batch);
    BMPC_ASSERT(shards_[0].trace.td_targets.cols() == Index{batch.horizon} * batch.size,
                "model_forward: compute_td_targets first");
    return model_forward_on(shards_.single(rng_), batch);
  }

  /// Step 3: ∂total/∂θ of the last model_forward into model_grads() (and
  /// termination_grads()), zeroed first.
  void model_backward(const TrainingBatch<D, S>& batch) { model_backward_on(shards_.single(rng_), batch); }

  /// Step 4 (docs/algorithm.md §3.3): global-norm clip of all model gradients (the
  /// termination head's included), then Adam (encoder lr × scale). Returns the norm
  /// before clipping.
  S apply_model_step() { return model_step(nn::global_norm<S>({model_grads(), termination_grads()})); }

  /// Step 5, imitation (learn::Imitation): the loss of policy `k` on latents `zs`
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
    Shard& sh = shards_.single(rng_);
    PolicyTrace& tr = trace_of(sh, k);
    ImitationTerm::forward(model_, k, zs, expert_mean, expert_std, eps, tr, sh.policy[k], *sh.rng);
    if (update_scale) update_scale_from(k, tr.kl.data(), batch_size, tr.scale_step);
    return ImitationTerm::loss(config_, state(k).scale.value(), batch_size, tr);
  }

  /// Step 6, imitation: ∂(policy loss)/∂θ of the last policy_forward of policy `k` into
  /// policy_grads(k).
  void policy_backward(const Batch<action_dim>& expert_mean, const Batch<action_dim>& expert_std, Index batch_size,
                       int k = 0) {
    Shard& sh = shards_.single(rng_);
    ImitationTerm::backward(model_, k, config_, state(k).scale.value(), batch_size, expert_mean, expert_std,
                            trace_of(sh, k), sh.policy[k]);
  }

  /// \brief Step 5, max-Q (learn::MaxQ): the loss of policy `k` on latents `zs`
  /// (latent × steps · size, detached; all H + 1 rollout latents) with noise `eps` and
  /// one pair of online Q members (`pair`, or drawn). With `update_scale` the policy's
  /// running scale first moves from the t = 0 values of Q. Returns (1/steps) Σ_t ρ^t ·
  /// mean_b −(entropy_coef · scaled_entropy_t + Q_t / S).
  S q_policy_forward(ConstRef<latent_dim> zs, const Batch<action_dim>& eps, Index batch_size, bool update_scale,
                     const MemberPair* pair = nullptr, int k = 0)
    requires(q_value)
  {
    const Index n = zs.cols();
    BMPC_ASSERT(batch_size > 0 && n % batch_size == 0, "q_policy_forward: columns must be whole steps");
    check_size("q_policy_forward: eps columns", n, eps.cols());
    Shard& sh = shards_.single(rng_);
    PolicyTrace& tr = trace_of(sh, k);
    learn::MaxQ<D, S>::forward(model_, value_train_, k, zs, eps, pair != nullptr ? *pair : draw_pair(num_q, rng_), tr,
                               sh.policy[k], sh.q, *sh.rng);
    if (update_scale) update_scale_from(k, tr.q.data(), batch_size, tr.scale_step);
    return learn::MaxQ<D, S>::loss(config_, state(k).scale.value(), batch_size, tr);
  }

  /// Step 6, max-Q: ∂(policy loss)/∂θ of the last q_policy_forward of policy `k` into
  /// policy_grads(k).
  void q_policy_backward(Index batch_size, int k = 0)
    requires(q_value)
  {
    Shard& sh = shards_.single(rng_);
    learn::MaxQ<D, S>::backward(model_, value_train_, k, config_, state(k).scale.value(), batch_size, trace_of(sh, k),
                                sh.policy[k], sh.q);
  }

  /// Step 7: clip policy `k`'s gradient and take its Adam step (eps 1e-5). Returns the
  /// norm before clipping.
  S apply_policy_step(int k = 0) { return policy_step(k, nn::global_norm<S>({policy_grads(k)})); }

  /// Step 8 (docs/algorithm.md §1.4): θ̄ ← θ̄ + τ (θ - θ̄) for every target value parameter.
  void update_target() {
    const auto source = model_.model_params().segment(ModelType::value_offset, ModelType::value_param_count);
    shards_.split(target_value_.size(), [&](Index first, Index count) {
      nn::polyak_update<S>(target_value_.segment(first, count), source.segment(first, count),
                           static_cast<S>(config_.tau));
    });
  }

  /// Throws ConfigError when `config` does not fit these sizes: the value target must
  /// match the value net (model-based for V, Q-iteration for Q), a max-Q policy needs a
  /// Q ensemble, and Q-iteration has no TD horizon.
  static void check_recipe(const ModelConfig&, const LearnerConfig& config) {
    if (const char* why = recipe_mismatch(D, config)) throw ConfigError(std::string("LearnerConfig: ") + why);
  }

 private:
  // Steps 4 and 7 given the norm of the gradients (the update has it already).
  S model_step(S norm) {
    const S coef = nn::clip_coefficient(norm, static_cast<S>(config_.grad_clip_norm));
    const nn::AdamConfig base{.lr = config_.lr, .beta1 = config_.adam_beta1, .beta2 = config_.adam_beta2,
                              .eps = config_.adam_eps};
    nn::AdamConfig encoder = base;
    encoder.lr = config_.lr * config_.enc_lr_scale;
    clipped_adam(model_.model_params(), model_grads(), coef,
                 std::array{AdamGroup{nn::AdamStep<S>::begin(encoder, encoder_adam_), &encoder_adam_, 0},
                            AdamGroup{nn::AdamStep<S>::begin(base, rest_adam_), &rest_adam_, Encoder::param_count}});
    if (model_.config().episodic) {
      clipped_adam(model_.termination_params(), termination_grads(), coef,
                   std::array{AdamGroup{nn::AdamStep<S>::begin(base, termination_adam_), &termination_adam_, 0}});
    }
    return norm;
  }
  S policy_step(int k, S norm) {
    const S coef = nn::clip_coefficient(norm, static_cast<S>(config_.pi_grad_clip_norm));
    const nn::AdamConfig adam{.lr = config_.pi_lr, .beta1 = config_.adam_beta1, .beta2 = config_.adam_beta2,
                              .eps = config_.pi_adam_eps};
    nn::AdamState<S>& st = state(k).adam;
    clipped_adam(model_.policy_params(k), policy_grads(k), coef,
                 std::array{AdamGroup{nn::AdamStep<S>::begin(adam, st), &st, 0}});
    return norm;
  }

  // One Adam group of an arena: its step, its state, and where it starts (it spans
  // state->size() parameters).
  struct AdamGroup {
    nn::AdamStep<S> step;
    nn::AdamState<S>* state;
    Index first;
  };
  // The gradients scaled by `coef` (the clip, when coef < 1), then the Adam steps of the
  // arena's groups: elementwise, so the pool's threads take parts of it (Shards::split)
  // and compute what one pass computes.
  template <std::size_t N>
  void clipped_adam(nn::Arena<S>& params, nn::Arena<S>& grads, S coef, const std::array<AdamGroup, N>& groups) {
    shards_.split(params.size(), [&](Index first, Index count) {
      if (coef < S(1)) grads.segment(first, count) *= coef;
      for (const AdamGroup& g : groups) {
        const Index size = g.state->size();
        const Index lo = std::max(first, g.first), hi = std::min(first + count, g.first + size);
        if (lo < hi) g.step.apply(*g.state, params.segment(g.first, size), grads.segment(g.first, size), lo - g.first, hi - lo);
      }
    });
  }

  // One policy's optimiser and running scale.
  struct PolicyState {
    nn::AdamState<S> adam;
    RunningScale<S> scale;
  };

  // One shard of an update: its sequences, its gradients and every term's data and trace
  // on its columns (shard 0 alone serves a one-thread update and the public step functions).
  struct Shard : learn::ShardBase<S> {
    TrainingBatch<D, S> batch;  // its sequences (several shards)
    Batch<action_dim> td_eps;   // its columns of the update's noise (several shards)
    std::array<Batch<action_dim>, num_policies> policy_eps;
    ModelLosses<S> losses;
    S policy_loss = 0;
    nn::Arena<S> grads, termination_grads;
    Trace trace;
    PolicyTrace policy_b_trace;
    Workspace ws;
    typename TdTerm::Data td;
    typename ModelTerm::Data model;
    std::array<typename ImitationTerm::Data, num_policies> policy;
    struct NoQ {};
    std::conditional_t<q_value, learn::QPairData<D, S>, NoQ> q;  // a max-Q step's Q pair
  };

  static std::span<S> span_of(nn::Arena<S>& arena) noexcept {
    return {arena.data(), static_cast<std::size_t>(arena.size())};
  }

  PolicyState& state(int k) noexcept { return policies_[static_cast<std::size_t>(k)]; }
  const PolicyState& state(int k) const noexcept { return policies_[static_cast<std::size_t>(k)]; }
  static PolicyTrace& trace_of(Shard& sh, int k) noexcept {
    return k == 0 ? static_cast<PolicyTrace&>(sh.trace) : sh.policy_b_trace;
  }
  static const PolicyTrace& trace_of(const Shard& sh, int k) noexcept {
    return k == 0 ? static_cast<const PolicyTrace&>(sh.trace) : sh.policy_b_trace;
  }

  void size_shard(Shard& sh) {
    sh.grads = nn::Arena<S>::Zero(model_param_count);
    sh.termination_grads = nn::Arena<S>::Zero(model_.termination_params().size());
    for (auto& p : sh.policy) p.grads = nn::Arena<S>::Zero(policy_param_count);
  }

  // The terms on one shard's columns.
  void td_targets_on(Shard& sh, const TrainingBatch<D, S>& batch, const Batch<action_dim>& eps, MemberPair pair) {
    const Index columns = (batch.horizon + 1) * batch.size;
    // The targets are computed in fp32 whatever precision the model acts in.
    if (sh.ws.capacity < columns) sh.ws = model_.make_workspace(columns, nn::Precision::fp32);
    TdTerm::forward(model_, target_value_.data(), config_, batch, eps, pair, sh.trace, sh.td, sh.ws);
  }
  ModelLosses<S> model_forward_on(Shard& sh, const TrainingBatch<D, S>& batch) {
    return ModelTerm::forward(model_, value_train_, config_, batch, sh.trace.true_zs, sh.trace.td_targets, sh.trace,
                              sh.model, *sh.rng);
  }
  void model_backward_on(Shard& sh, const TrainingBatch<D, S>& batch) {
    ModelTerm::backward(model_, value_train_, config_, batch, sh.trace.true_zs, sh.trace, sh.model, sh.grads,
                        sh.termination_grads);
  }

  // Policy k's running-scale values of this rank's batch, the t = 0 values of every shard
  // in sequence order (KL for imitation, Q for max-Q), in this rank's slot of a gather.
  std::span<S> gather_scale_values(int k, int shards, Index b) {
    const std::span<S> mine = comm_->slot(scale_values_[k], static_cast<std::size_t>(b));
    for (int s = 0; s < shards; ++s) {
      const PolicyTrace& tr = trace_of(shards_[s], k);
      const S* values = objective(k) == PolicyObjective::imitation ? tr.kl.data() : tr.q.data();
      std::copy(values, values + shards_[s].size, mine.begin() + shards_[s].first);
    }
    return std::span<S>(scale_values_[k]);
  }

  // Moves policy k's running scale from the `n` values of a whole batch on this rank and
  // every other rank's (the public step functions).
  template <typename Step>
  void update_scale_from(int k, const S* values, Index n, Step& step) {
    const std::span<S> mine = comm_->slot(scale_values_[k], static_cast<std::size_t>(n));
    std::copy(values, values + n, mine.begin());
    const std::span<S> gathered(scale_values_[k]);
    comm_->reduce<S>({}, std::span<const std::span<S>>(&gathered, 1), packed_);
    step = state(k).scale.update(gathered.data(), gathered.size());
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

  // The learner's state by name (bmpc/learn/update.hpp).
  template <typename Self, typename V>
  static void visit_state_of(Self& self, V& v);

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

  void check_batch(const TrainingBatch<D, S>& batch) const { check_training_batch(batch, model_.config().episodic); }

  LearnerConfig config_;
  ModelType model_;
  Value value_train_;  // the value net's structure with the training dropout
  Rng rng_;
  Communicator* comm_ = &single_process();
  std::vector<S> packed_;  // the spans of one reduction across the ranks
  nn::Arena<S> target_value_;
  nn::AdamState<S> encoder_adam_, rest_adam_, termination_adam_;
  std::array<PolicyState, num_policies> policies_;

  // Training scratch (grows on the first update, then reused).
  learn::Shards<Shard> shards_;
  Batch<action_dim> td_eps_;
  std::array<Batch<action_dim>, num_policies> policy_draws_;     // each policy's drawn noise
  std::array<const Batch<action_dim>*, num_policies> policy_eps_{};  // its noise: drawn or fixed
  std::array<std::vector<S>, num_policies> scale_values_;  // its running-scale values, every rank's
};

}  // namespace bmpc

#include "bmpc/learn/update.hpp"
