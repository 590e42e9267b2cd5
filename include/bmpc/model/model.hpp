#pragma once
/// \file
/// \brief `Model<D, S>`: the inference model (docs/algorithm.md §1): encoder, dynamics,
/// reward, value ensemble and policy prior, their parameters and the allocation-free
/// inference calls. It satisfies PlanningModel, and it is what deployment loads; the
/// learner (bmpc/model/learner.hpp) trains it.

#include <Eigen/Core>
#include <array>
#include <cstdint>

#include "bmpc/detail/macros.hpp"
#include "bmpc/io/state.hpp"
#include "bmpc/math/random.hpp"
#include "bmpc/math/two_hot.hpp"
#include "bmpc/model/config.hpp"
#include "bmpc/model/dims.hpp"
#include "bmpc/model/networks.hpp"
#include "bmpc/model/policy_head.hpp"
#include "bmpc/nn/init.hpp"
#include "bmpc/nn/tensor.hpp"
#include "bmpc/planning/model_concept.hpp"

namespace bmpc {

/// \brief The inference model: parameters and inference calls, nothing for training.
///
/// Parameters: one model arena, encoder | dynamics | reward | value_0 … value_{q-1},
/// and a policy arena. Inference calls take a Workspace sized once and allocate nothing.
/// \tparam D the sizes
/// \tparam S scalar type (float; double for the reference and gradient tests)
template <Dims D, typename S = float>
class Model {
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
  /// Scalars of the whole value ensemble.
  static constexpr Index value_param_count = Index{num_q} * Value::param_count;
  /// Scalars in the model arena.
  static constexpr Index model_param_count = value_offset + value_param_count;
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

  /// Validates `config` (throws ConfigError) and allocates zeroed parameters; a learner
  /// initialises them, or a checkpoint or exported file is loaded into them.
  explicit Model(const ModelConfig& config)
      : config_((config.validate(), config)),
        two_hot_(config.vmin, config.vmax),
        params_(nn::Arena<S>::Zero(model_param_count)),
        policy_params_(nn::Arena<S>::Zero(policy_param_count)) {}

  /// Initialises every parameter as docs/algorithm.md §1.4 says, drawing from `rng`
  /// (encoder, dynamics, reward, value members, policy, in that order).
  void initialize(Rng& rng, ValueInit value_init = ValueInit::spec) {
    encoder_.init(params_.data() + encoder_offset, rng);
    dynamics_.init(params_.data() + dynamics_offset, rng);
    reward_.init(params_.data() + reward_offset, rng, nn::InitOptions{.last_layer = nn::LastLayer::zero});
    const nn::InitOptions options = value_init == ValueInit::spec
                                        ? nn::InitOptions{.last_layer = nn::LastLayer::zero}
                                        : nn::InitOptions{.scheme = nn::InitScheme::torch_default,
                                                          .last_layer = nn::LastLayer::zero_weight};
    for (int q = 0; q < num_q; ++q) value_.init(value_params(q), rng, options);
    policy_.init(policy_params_.data(), rng);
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
  /// The policy arena.
  nn::Arena<S>& policy_params() noexcept { return policy_params_; }
  /// The policy arena.
  const nn::Arena<S>& policy_params() const noexcept { return policy_params_; }
  /// Parameters of value member `q` (0 ≤ q < num_q) inside the model arena.
  S* value_params(int q) noexcept { return params_.data() + value_offset + q * Value::param_count; }
  /// Parameters of value member `q` (0 ≤ q < num_q) inside the model arena.
  const S* value_params(int q) const noexcept { return params_.data() + value_offset + q * Value::param_count; }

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
  /// "encoder.layer0.linear.weight", "value.q1.layer2.linear.bias", "policy.…".
  template <typename F>
  void for_each_tensor(F&& f) {
    visit<Encoder>(f, "encoder.", params_.data() + encoder_offset);
    visit<Dynamics>(f, "dynamics.", params_.data() + dynamics_offset);
    visit<Reward>(f, "reward.", params_.data() + reward_offset);
    for (int q = 0; q < num_q; ++q) visit<Value>(f, "value.q" + std::to_string(q) + ".", value_params(q));
    visit<Policy>(f, "policy.", policy_params_.data());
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
  BMPC_NONBLOCKING void encode(ConstRef<obs_dim> obs, Ref<latent_dim> z, Workspace& ws) const noexcept {
    encoder_.forward(params_.data() + encoder_offset, obs, z, ws.encoder);
  }

  /// z' = dynamics([z, a]).
  BMPC_NONBLOCKING void next(ConstRef<latent_dim> z, ConstRef<action_dim> a, Ref<latent_dim> z_next,
                             Workspace& ws) const noexcept {
    auto za = concat(z, a, ws);
    dynamics_.forward(params_.data() + dynamics_offset, za, z_next, ws.dynamics);
  }

  /// r̂ = decoded reward([z, a]); the logits stay in ws.logits.
  BMPC_NONBLOCKING void reward(ConstRef<latent_dim> z, ConstRef<action_dim> a, Ref<1> r, Workspace& ws) const
      noexcept {
    auto za = concat(z, a, ws);
    auto logits = ws.logits.leftCols(z.cols());
    reward_.forward(params_.data() + reward_offset, za, logits, ws.reward);
    two_hot_.decode_batch(logits, r);
  }

  /// Mean decoded value of the ensemble in eval mode (two members drawn with `rng`
  /// when num_q > 2).
  BMPC_NONBLOCKING void value(ConstRef<latent_dim> z, Ref<1> v, Workspace& ws, Rng& rng) const noexcept {
    ensemble_value(params_.data() + value_offset, z, v, ws, rng);
  }

  /// \brief Mean decoded value of the ensemble whose members start at `members` (this
  /// model's or a target copy of the same layout), two members drawn with `rng` when
  /// num_q > 2; optionally every member's logits and decoded values.
  BMPC_NONBLOCKING void ensemble_value(const S* members, ConstRef<latent_dim> z, Ref<1> v, Workspace& ws, Rng& rng,
                                       std::array<Batch<num_bins>, num_q>* logits_out = nullptr,
                                       Eigen::Matrix<S, num_q, Eigen::Dynamic>* members_out = nullptr) const
      noexcept {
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
      value_.forward(members + q * Value::param_count, z, logits, ws.value);
      two_hot_.decode_batch(logits, member);
      if (logits_out != nullptr) (*logits_out)[q] = logits;
      if (members_out != nullptr) members_out->row(q) = member;
      if (used) v += member;
    }
    v *= S(0.5);
  }

  /// A policy sample (PlanningModel): the acting bounds, or the exploration bounds
  /// when `query.explore` (docs/algorithm.md §1.3).
  BMPC_NONBLOCKING void policy(ConstRef<latent_dim> z, ConstRef<action_dim> eps, PolicyQuery query,
                               Ref<action_dim> action, Workspace& ws) const noexcept {
    sample_policy(z, eps, query.explore ? config_.explore_log_std : config_.log_std, action, ws);
  }

  /// Policy sample a = clamp(tanh(μ_raw) + σ ε, -1, 1) with log σ squashed into
  /// `bounds`; optionally also the mean tanh(μ_raw) and σ. The outputs (μ_raw; s_raw)
  /// stay in ws.policy_out.
  BMPC_NONBLOCKING void sample_policy(ConstRef<latent_dim> z, ConstRef<action_dim> eps, const LogStdBounds& bounds,
                                      Ref<action_dim> action, Workspace& ws, Ref<action_dim>* mean = nullptr,
                                      Ref<action_dim>* std = nullptr) const noexcept {
    auto out = ws.policy_out.leftCols(z.cols());
    policy_.forward(policy_params_.data(), z, out, ws.policy);
    policy_head::sample<action_dim>(out, eps, bounds, action, mean, std);
  }

  /// The network policy's deterministic action tanh(μ_raw) (docs/algorithm.md §6.4).
  BMPC_NONBLOCKING void policy_mean(ConstRef<latent_dim> z, Ref<action_dim> mean, Workspace& ws) const noexcept {
    auto out = ws.policy_out.leftCols(z.cols());
    policy_.forward(policy_params_.data(), z, out, ws.policy);
    policy_head::mean_action<action_dim>(out, mean);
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
    v.tensor("model.policy", state::span(self.policy_params_), Check::finite, Kind::trainable);
  }

  template <typename Net, typename F>
  static void visit(F& f, const std::string& prefix, S* params) {
    Net::for_each_tensor([&](const nn::TensorInfo& t) { f(prefix + t.name, t, params + t.offset); });
  }

  /// [z; a] in the workspace's concatenation buffer.
  auto concat(ConstRef<latent_dim> z, ConstRef<action_dim> a, Workspace& ws) const noexcept {
    const Index n = z.cols();
    BMPC_ASSERT(n <= ws.capacity, "Model: batch larger than the workspace");
    auto za = ws.za.leftCols(n);
    za.topRows(latent_dim) = z;
    za.bottomRows(action_dim) = a;
    return za;
  }

  ModelConfig config_;
  TwoHot<num_bins> two_hot_;
  Encoder encoder_;
  Dynamics dynamics_;
  Reward reward_;
  Value value_;
  Policy policy_;
  nn::Arena<S> params_, policy_params_;
};

}  // namespace bmpc
