#pragma once
/// \file
/// \brief `Model<D, S>`: the inference model (docs/algorithm.md §1): encoder, dynamics,
/// reward, value ensemble (V(z), or Q(z, a) for the Q-iteration recipes), one or two
/// policies and, for episodic tasks, a termination head; their parameters and the
/// allocation-free inference calls. It satisfies PlanningModel, and it is what
/// deployment loads; the learner (bmpc/learn/learner.hpp) trains it.

#include <Eigen/Core>
#include <array>
#include <memory>
#include <cstdint>
#include <type_traits>

#include "bmpc/core/dims.hpp"
#include "bmpc/core/error.hpp"
#include "bmpc/core/macros.hpp"
#include "bmpc/core/state_entry.hpp"
#include "bmpc/math/random.hpp"
#include "bmpc/math/two_hot.hpp"
#include "bmpc/model/config.hpp"
#include "bmpc/model/networks.hpp"
#include "bmpc/model/policy_head.hpp"
#include "bmpc/nn/init.hpp"
#include "bmpc/nn/tensor.hpp"
#include "bmpc/planning/model_concept.hpp"

namespace bmpc {

/// Two distinct members of an ensemble, drawn together for one call (docs/algorithm.md §1.2).
using MemberPair = std::array<int, 2>;

/// How two members' values are combined.
enum class Reduce {
  average,  ///< (v_i + v_j) / 2
  minimum,  ///< min(v_i, v_j)
};

/// Two distinct members of an ensemble of `n`, uniform over the pairs (no draw when n = 2).
inline MemberPair draw_pair(int n, Rng& rng) noexcept {
  if (n == 2) return {0, 1};
  const int first = static_cast<int>(rng.below(static_cast<std::uint64_t>(n)));
  int second = static_cast<int>(rng.below(static_cast<std::uint64_t>(n - 1)));
  if (second >= first) ++second;
  return {first, second};
}

/// \brief The inference model: parameters and inference calls, nothing for training.
///
/// Parameters: one model arena, encoder | dynamics | reward | value_0 … value_{q-1};
/// one arena per policy; a termination arena (empty unless the model is episodic).
/// Inference calls take a Workspace sized once and allocate nothing.
/// \tparam D the sizes (with the value input and the number of policies)
/// \tparam S scalar type (float; double for the reference and gradient tests)
template <Dims D, typename S = float>
class Model {
 public:
  using Scalar = S;                                ///< the scalar type
  using Nets = Networks<D, S>;                     ///< the network types
  using Encoder = typename Nets::Encoder;          ///< obs → latent
  using Dynamics = typename Nets::Dynamics;        ///< [z, a] → next latent
  using Reward = typename Nets::Reward;            ///< [z, a] → reward logits
  using Value = typename Nets::Value;              ///< z or [z, a] → value logits (one ensemble member)
  using Policy = typename Nets::Policy;            ///< z → (μ_raw, s_raw)
  using Termination = typename Nets::Termination;  ///< z → termination logit
  using Index = nn::Index;                         ///< sizes and column indices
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
  static constexpr int num_policies = D.num_policies; ///< network policies (1 or 2)
  static constexpr int za_dim = D.latent + D.action;  ///< rows of [z; a]
  static constexpr bool q_value = D.value == ValueInput::state_action;  ///< a Q(z, a) ensemble
  static constexpr int value_input_dim = D.value_input_dim();          ///< rows of a value member's input

  /// Start of the encoder's parameters in the model arena (in scalars).
  static constexpr Index encoder_offset = 0;
  /// Start of the dynamics' parameters in the model arena.
  static constexpr Index dynamics_offset = Encoder::param_count;
  /// Start of the reward net's parameters in the model arena.
  static constexpr Index reward_offset = dynamics_offset + Dynamics::param_count;
  /// Start of value member 0 in the model arena; member q starts q · Value::param_count later.
  static constexpr Index value_offset = reward_offset + Reward::param_count;
  /// Scalars of the whole value ensemble.
  static constexpr Index value_param_count = Index{num_q} * Value::param_count;
  /// Scalars in the model arena.
  static constexpr Index model_param_count = value_offset + value_param_count;
  /// Scalars in one policy arena.
  static constexpr Index policy_param_count = Policy::param_count;

  /// Scratch of the inference calls, for at most `capacity` samples per call.
  struct Workspace {
    typename Encoder::Workspace encoder;          ///< encoder scratch
    typename Dynamics::Workspace dynamics;        ///< dynamics scratch
    typename Reward::Workspace reward;            ///< reward net scratch
    typename Value::Workspace value;              ///< value net scratch (shared by the members)
    typename Policy::Workspace policy;            ///< policy scratch
    typename Termination::Workspace termination;  ///< termination head scratch
    Batch<za_dim> za;                       ///< [z; a]: za_dim × capacity
    Batch<num_bins> logits;                 ///< reward or value logits: num_bins × capacity
    Batch<2 * D.action> policy_out;         ///< (μ_raw; s_raw): 2 · action × capacity
    Batch<1> member;                        ///< one member's decoded value: 1 × capacity
    Batch<1> other;                         ///< the pair's other member: 1 × capacity
    Index capacity = 0;                     ///< most samples (columns) per call
  };

  /// Validates `config` (throws ConfigError) and allocates zeroed parameters; a learner
  /// initialises them, or a checkpoint or exported file is loaded into them.
  explicit Model(const ModelConfig& config)
      : config_((config.validate(), config)),
        two_hot_(config.vmin, config.vmax),
        params_(nn::Arena<S>::Zero(model_param_count)),
        termination_params_(nn::Arena<S>::Zero(config.episodic ? Termination::param_count : 0)) {
    for (auto& p : policy_params_) p = nn::Arena<S>::Zero(policy_param_count);
  }

  /// Initialises every parameter as docs/algorithm.md §1.4 says, drawing from `rng`
  /// (encoder, dynamics, reward, value members, the policies, the termination head).
  void initialize(Rng& rng, ValueInit value_init = ValueInit::spec) {
    encoder_.init(params_.data() + encoder_offset, rng);
    dynamics_.init(params_.data() + dynamics_offset, rng);
    reward_.init(params_.data() + reward_offset, rng, nn::InitOptions{.last_layer = nn::LastLayer::zero});
    const nn::InitOptions options = value_init == ValueInit::spec
                                        ? nn::InitOptions{.last_layer = nn::LastLayer::zero}
                                        : nn::InitOptions{.scheme = nn::InitScheme::torch_default,
                                                          .last_layer = nn::LastLayer::zero_weight};
    for (int q = 0; q < num_q; ++q) value_.init(value_params(q), rng, options);
    for (auto& p : policy_params_) policy_.init(p.data(), rng);
    if (config_.episodic) termination_.init(termination_params_.data(), rng);
    refresh_bf16();
  }

  /// The validated configuration.
  const ModelConfig& config() const noexcept { return config_; }
  /// γ of the value and of the planner's returns.
  double discount() const noexcept { return config_.discount; }
  /// The two-hot codec of rewards and values (support [vmin, vmax], symlog space).
  const TwoHot<num_bins>& two_hot() const noexcept { return two_hot_; }

  /// The model arena: encoder | dynamics | reward | value_0 … value_{q-1}.
  nn::Arena<S>& model_params() noexcept { return params_; }
  /// The model arena: encoder | dynamics | reward | value_0 … value_{q-1}.
  const nn::Arena<S>& model_params() const noexcept { return params_; }
  /// The arena of policy `k` (0: A, the default; 1: B).
  nn::Arena<S>& policy_params(int k = 0) noexcept { return policy_params_[static_cast<std::size_t>(k)]; }
  /// The arena of policy `k` (0: A, the default; 1: B).
  const nn::Arena<S>& policy_params(int k = 0) const noexcept { return policy_params_[static_cast<std::size_t>(k)]; }
  /// The termination head's arena (empty unless the model is episodic).
  nn::Arena<S>& termination_params() noexcept { return termination_params_; }
  /// The termination head's arena (empty unless the model is episodic).
  const nn::Arena<S>& termination_params() const noexcept { return termination_params_; }
  /// Parameters of value member `q` (0 ≤ q < num_q) inside the model arena.
  S* value_params(int q) noexcept { return params_.data() + value_offset + q * Value::param_count; }
  /// Parameters of value member `q` (0 ≤ q < num_q) inside the model arena.
  const S* value_params(int q) const noexcept { return params_.data() + value_offset + q * Value::param_count; }

  /// Copies the parameters of `other`, a model of the same configuration, without
  /// allocating: how the actor's weight snapshots are refreshed (bmpc/online/).
  void copy_parameters_from(const Model& other) noexcept {
    BMPC_ASSERT(termination_params_.size() == other.termination_params_.size(),
                "Model::copy_parameters_from: the models differ in their termination head");
    params_ = other.params_;
    for (std::size_t k = 0; k < policy_params_.size(); ++k) policy_params_[k] = other.policy_params_[k];
    termination_params_ = other.termination_params_;
    refresh_bf16();
  }

  /// Computes the inference calls' products in `precision` from now on (allocates).
  /// Workspaces made before keep computing in fp32: make them after this call. In bf16
  /// the weights are converted here and by refresh_bf16(), which whoever writes the
  /// weights calls afterwards (initialize and copy_parameters_from do; writes through
  /// model_params() or policy_params(), and loading a state, do not).
  void set_precision(nn::Precision precision) {
    static_assert(std::is_same_v<S, float> || std::is_same_v<S, double>);
    if constexpr (std::is_same_v<S, float>) {
      precision_ = precision;
      if (precision == nn::Precision::fp32) bf16_.reset();
      refresh_bf16();
    } else {
      if (precision != nn::Precision::fp32) throw ConfigError("Model: bf16 products are for float models");
    }
  }
  /// The precision of the inference calls' products (fp32 unless set_precision said otherwise).
  nn::Precision precision() const noexcept { return precision_; }
  /// Converts the weights to bf16 again after they changed (nothing in fp32), in place:
  /// it allocates only the first time. Not while another thread plans with this model.
  void refresh_bf16() {
    if constexpr (std::is_same_v<S, float>) {
      if (precision_ != nn::Precision::bf16) return;
      if (bf16_.get() == nullptr) bf16_.reset(new Bf16Mirror);
      Encoder::to_bf16(params_.data() + encoder_offset, bf16_->encoder);
      Dynamics::to_bf16(params_.data() + dynamics_offset, bf16_->dynamics);
      Reward::to_bf16(params_.data() + reward_offset, bf16_->reward);
      for (int q = 0; q < num_q; ++q) Value::to_bf16(value_params(q), bf16_->value[static_cast<std::size_t>(q)]);
      for (std::size_t k = 0; k < policy_params_.size(); ++k) Policy::to_bf16(policy_params_[k].data(), bf16_->policy[k]);
      if (config_.episodic) Termination::to_bf16(termination_params_.data(), bf16_->termination);
    }
  }

  /// The state (docs/design.md, "State"): one trainable tensor per network.
  template <typename V>
  void visit_state(V&& v) {
    visit_state_of(*this, v);
  }
  /// The state, read only.
  template <typename V>
  void visit_state(V&& v) const {
    visit_state_of(*this, v);
  }

  /// Visits every parameter tensor: f(name, info, param), names
  /// "encoder.layer0.linear.weight", "value.q1.layer2.linear.bias", "policy.…",
  /// "policy_b.…", "termination.…".
  template <typename F>
  void for_each_tensor(F&& f) {
    visit<Encoder>(f, "encoder.", params_.data() + encoder_offset);
    visit<Dynamics>(f, "dynamics.", params_.data() + dynamics_offset);
    visit<Reward>(f, "reward.", params_.data() + reward_offset);
    for (int q = 0; q < num_q; ++q) visit<Value>(f, "value.q" + std::to_string(q) + ".", value_params(q));
    visit<Policy>(f, "policy.", policy_params_[0].data());
    if constexpr (num_policies == 2) visit<Policy>(f, "policy_b.", policy_params_[1].data());
    if (config_.episodic) visit<Termination>(f, "termination.", termination_params_.data());
  }

  // ---------------------------------------------------------------- inference

  /// A Workspace for calls of at most `capacity` samples, computing in precision().
  Workspace make_workspace(Index capacity) const { return make_workspace(capacity, precision_); }

  /// A Workspace for calls of at most `capacity` samples whose products are computed in
  /// `precision` (fp32 whatever the model's precision: the learner's targets).
  Workspace make_workspace(Index capacity, nn::Precision precision) const {
    Workspace ws;
    ws.capacity = capacity;
    ws.encoder = encoder_.make_workspace(capacity, precision);
    ws.dynamics = dynamics_.make_workspace(capacity, precision);
    ws.reward = reward_.make_workspace(capacity, precision);
    ws.value = value_.make_workspace(capacity, precision);
    ws.policy = policy_.make_workspace(capacity, precision);
    if (config_.episodic) ws.termination = termination_.make_workspace(capacity, precision);
    ws.za.resize(za_dim, capacity);
    ws.logits.resize(num_bins, capacity);
    ws.policy_out.resize(2 * D.action, capacity);
    ws.member.resize(1, capacity);
    ws.other.resize(1, capacity);
    return ws;
  }

  /// z = encoder(obs).
  BMPC_NONBLOCKING void encode(ConstRef<obs_dim> obs, Ref<latent_dim> z, Workspace& ws) const noexcept {
    encoder_.forward(params_.data() + encoder_offset, obs, z, ws.encoder, bf16_ ? &bf16_->encoder : nullptr);
  }

  /// z' = dynamics([z, a]).
  BMPC_NONBLOCKING void next(ConstRef<latent_dim> z, ConstRef<action_dim> a, Ref<latent_dim> z_next,
                             Workspace& ws) const noexcept {
    auto za = concat(z, a, ws);
    dynamics_.forward(params_.data() + dynamics_offset, za, z_next, ws.dynamics, bf16_ ? &bf16_->dynamics : nullptr);
  }

  /// r̂ = decoded reward([z, a]); the logits stay in ws.logits.
  BMPC_NONBLOCKING void reward(ConstRef<latent_dim> z, ConstRef<action_dim> a, Ref<1> r, Workspace& ws) const
      noexcept {
    auto za = concat(z, a, ws);
    auto logits = ws.logits.leftCols(z.cols());
    reward_.forward(params_.data() + reward_offset, za, logits, ws.reward, bf16_ ? &bf16_->reward : nullptr);
    two_hot_.decode_batch(logits, r);
  }

  /// Mean decoded value of the V ensemble in eval mode (two members drawn with `rng`
  /// when num_q > 2): the terminal value of a V model.
  BMPC_NONBLOCKING void value(ConstRef<latent_dim> z, Ref<1> v, Workspace& ws, Rng& rng) const noexcept
    requires(!q_value)
  {
    ensemble_value(params_.data() + value_offset, z, v, ws, draw_pair(num_q, rng), Reduce::average);
  }

  /// Average decoded value of two Q members drawn with `rng`, in eval mode, at (z, a):
  /// the terminal value of a Q model at a policy sample (docs/recipes.md §3.6).
  BMPC_NONBLOCKING void action_value(ConstRef<latent_dim> z, ConstRef<action_dim> a, Ref<1> v, Workspace& ws,
                                     Rng& rng) const noexcept
    requires(q_value)
  {
    ensemble_value(params_.data() + value_offset, concat(z, a, ws), v, ws, draw_pair(num_q, rng), Reduce::average);
  }

  /// \brief The pair `pair` of the ensemble whose members start at `members` (this
  /// model's or a target copy of the same layout), reduced by `reduce`, at `input`
  /// (z for V, [z; a] for Q); optionally every member's logits and decoded values.
  BMPC_NONBLOCKING void ensemble_value(const S* members, ConstRef<value_input_dim> input, Ref<1> v, Workspace& ws,
                                       MemberPair pair, Reduce reduce,
                                       std::array<Batch<num_bins>, num_q>* logits_out = nullptr,
                                       Eigen::Matrix<S, num_q, Eigen::Dynamic>* members_out = nullptr) const
      noexcept {
    const Index n = input.cols();
    const bool tracing = logits_out != nullptr || members_out != nullptr;
    auto logits = ws.logits.leftCols(n);
    auto member = ws.member.leftCols(n);
    auto second = ws.other.leftCols(n);
    for (int q = 0; q < num_q; ++q) {
      if (q != pair[0] && q != pair[1] && !tracing) continue;
      // This model's members in bf16 where it computes in bf16; a target copy in fp32.
      const bool own = bf16_ && members == params_.data() + value_offset;
      value_.forward(members + q * Value::param_count, input, logits, ws.value,
                     own ? &bf16_->value[static_cast<std::size_t>(q)] : nullptr);
      two_hot_.decode_batch(logits, member);
      if (logits_out != nullptr) (*logits_out)[q] = logits;
      if (members_out != nullptr) members_out->row(q) = member;
      if (q == pair[0]) v = member;
      if (q == pair[1]) second = member;
    }
    if (reduce == Reduce::average) {
      v = S(0.5) * (v + second);
    } else {
      v = v.cwiseMin(second);
    }
  }

  /// A policy sample (PlanningModel): policy `query.policy` with its head's acting
  /// bounds, or its exploration bounds when `query.explore` (docs/algorithm.md §1.3).
  BMPC_NONBLOCKING void policy(ConstRef<latent_dim> z, ConstRef<action_dim> eps, PolicyQuery query,
                               Ref<action_dim> action, Workspace& ws) const noexcept {
    const PolicyHead& head = config_.head(query.policy);
    sample_policy(z, eps, head.kind, head.bounds(query.explore), action, ws, nullptr, nullptr, query.policy);
  }

  /// Policy `k`'s sample with head `kind` and log σ squashed into `bounds`; optionally
  /// also the mean tanh(μ_raw) and σ. The outputs (μ_raw; s_raw) stay in ws.policy_out.
  BMPC_NONBLOCKING void sample_policy(ConstRef<latent_dim> z, ConstRef<action_dim> eps, HeadKind kind,
                                      const LogStdBounds& bounds, Ref<action_dim> action, Workspace& ws,
                                      Ref<action_dim>* mean = nullptr, Ref<action_dim>* std = nullptr,
                                      int k = 0) const noexcept {
    auto out = ws.policy_out.leftCols(z.cols());
    policy_.forward(policy_params(k).data(), z, out, ws.policy, bf16_ ? &bf16_->policy[static_cast<std::size_t>(k)] : nullptr);
    policy_head::sample<action_dim>(kind, out, eps, bounds, action, mean, std);
  }

  /// BMPC-head sample of policy A with `bounds` (the golden reference's call).
  BMPC_NONBLOCKING void sample_policy(ConstRef<latent_dim> z, ConstRef<action_dim> eps, const LogStdBounds& bounds,
                                      Ref<action_dim> action, Workspace& ws, Ref<action_dim>* mean = nullptr,
                                      Ref<action_dim>* std = nullptr) const noexcept {
    sample_policy(z, eps, HeadKind::bmpc, bounds, action, ws, mean, std, 0);
  }

  /// The network policy's deterministic action tanh(μ_raw) (docs/algorithm.md §6.4).
  BMPC_NONBLOCKING void policy_mean(ConstRef<latent_dim> z, Ref<action_dim> mean, Workspace& ws, int k = 0) const
      noexcept {
    auto out = ws.policy_out.leftCols(z.cols());
    policy_.forward(policy_params(k).data(), z, out, ws.policy, bf16_ ? &bf16_->policy[static_cast<std::size_t>(k)] : nullptr);
    policy_head::mean_action<action_dim>(out, mean);
  }

  /// 1 where the termination head predicts a terminal state (logit > 0, i.e.
  /// sigmoid > 0.5), else 0; all 0 for a model that is not episodic (docs/algorithm.md §8).
  BMPC_NONBLOCKING void termination(ConstRef<latent_dim> z, Ref<1> done, Workspace& ws) const noexcept {
    if (!config_.episodic) {
      done.setZero();
      return;
    }
    termination_.forward(termination_params_.data(), z, done, ws.termination,
                         bf16_ && config_.episodic ? &bf16_->termination : nullptr);
    done = (done.array() > S(0)).template cast<S>().matrix();
  }

  /// The network types' instances (structure only; no parameters inside).
  const Encoder& encoder() const noexcept { return encoder_; }
  /// The dynamics network's structure.
  const Dynamics& dynamics() const noexcept { return dynamics_; }
  /// The reward network's structure.
  const Reward& reward_net() const noexcept { return reward_; }
  /// A value member's structure (inference: no dropout).
  const Value& value_net() const noexcept { return value_; }
  /// The policy network's structure.
  const Policy& policy_net() const noexcept { return policy_; }
  /// The termination head's structure.
  const Termination& termination_net() const noexcept { return termination_; }

  /// [z; a] in the workspace's concatenation buffer.
  auto concat(ConstRef<latent_dim> z, ConstRef<action_dim> a, Workspace& ws) const noexcept {
    const Index n = z.cols();
    BMPC_ASSERT(n <= ws.capacity, "Model: batch larger than the workspace");
    auto za = ws.za.leftCols(n);
    za.topRows(latent_dim) = z;
    za.bottomRows(action_dim) = a;
    return za;
  }

 private:
  template <typename Self, typename V>
  static void visit_state_of(Self& self, V& v) {
    auto& p = self.params_;
    v.tensor("model.encoder", state::span(p.segment(encoder_offset, Encoder::param_count)), Check::finite,
             Kind::trainable);
    v.tensor("model.dynamics", state::span(p.segment(dynamics_offset, Dynamics::param_count)), Check::finite,
             Kind::trainable);
    v.tensor("model.reward", state::span(p.segment(reward_offset, Reward::param_count)), Check::finite,
             Kind::trainable);
    v.tensor("model.value", state::span(p.segment(value_offset, value_param_count)), Check::finite, Kind::trainable);
    v.tensor("model.policy", state::span(self.policy_params_[0]), Check::finite, Kind::trainable);
    if constexpr (num_policies == 2) {
      v.tensor("model.policy_b", state::span(self.policy_params_[1]), Check::finite, Kind::trainable);
    }
    if (self.config_.episodic) {
      v.tensor("model.termination", state::span(self.termination_params_), Check::finite, Kind::trainable);
    }
  }

  template <typename Net, typename F>
  static void visit(F& f, const std::string& prefix, S* params) {
    Net::for_each_tensor([&](const nn::TensorInfo& t) { f(prefix + t.name, t, params + t.offset); });
  }

  ModelConfig config_;
  TwoHot<num_bins> two_hot_;
  Encoder encoder_;
  Dynamics dynamics_;
  Reward reward_;
  Value value_;
  Policy policy_;
  Termination termination_;
  nn::Arena<S> params_;
  std::array<nn::Arena<S>, num_policies> policy_params_;
  nn::Arena<S> termination_params_;

  // Every network's W in bf16 (set_precision); null in fp32. A copy of the model gets a
  // copy of it, so that each converts in place without allocating.
  struct Bf16Mirror {
    typename Encoder::Bf16Layers encoder;
    typename Dynamics::Bf16Layers dynamics;
    typename Reward::Bf16Layers reward;
    std::array<typename Value::Bf16Layers, num_q> value;
    std::array<typename Policy::Bf16Layers, num_policies> policy;
    typename Termination::Bf16Layers termination;
  };
  nn::Precision precision_ = nn::Precision::fp32;
  nn::DeepCopy<Bf16Mirror> bf16_;
};

}  // namespace bmpc
