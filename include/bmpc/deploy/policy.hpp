#pragma once
/// \file
/// \brief `Policy<D>`: the distilled network policy alone, for a real-time control loop
/// (docs/deployment.md). It holds the encoder's and the policy's weights and a
/// workspace for one observation; act() is noexcept and allocation-free.

#include <cstddef>
#include <filesystem>

#include "bmpc/core/macros.hpp"
#include "bmpc/core/state_entry.hpp"
#include "bmpc/env/environment.hpp"
#include "bmpc/io/checkpoint.hpp"
#include "bmpc/model/model.hpp"
#include "bmpc/model/networks.hpp"
#include "bmpc/model/policy_head.hpp"

namespace bmpc {

/// \brief The network policy a = tanh(μ_raw(encoder(obs))) of a trained model.
/// \tparam D the sizes the model was trained with
template <Dims D>
class Policy {
 public:
  using Nets = Networks<D, float>;            ///< the network types
  using Encoder = typename Nets::Encoder;     ///< obs → latent
  using PolicyNet = typename Nets::Policy;    ///< latent → (μ_raw, s_raw)
  using Obs = Observation<D.obs>;             ///< one observation
  using Action = ActionVector<D.action>;      ///< one action, in [-1, 1]
  static constexpr Dims dims = D;             ///< the sizes

  /// Zero weights (every action 0) until weights are copied or loaded.
  Policy()
      : encoder_params_(nn::Arena<float>::Zero(Encoder::param_count)),
        policy_params_(nn::Arena<float>::Zero(PolicyNet::param_count)),
        encoder_ws_(encoder_.make_workspace(1)),
        policy_ws_(policy_.make_workspace(1)),
        z_(D.latent, 1),
        out_(2 * D.action, 1) {
    action_.setZero();
  }

  /// A copy of the weights and the precision (with workspaces of its own).
  Policy(const Policy& other) : Policy() { *this = other; }
  /// Copies the weights and the precision; the workspaces stay this object's.
  Policy& operator=(const Policy& other) {
    encoder_params_ = other.encoder_params_;
    policy_params_ = other.policy_params_;
    rejected_ = other.rejected_;
    // New weights: converted again in bf16; in fp32 the workspaces serve as they are.
    if (other.precision_ != precision_ || precision_ == nn::Precision::bf16) set_precision(other.precision_);
    return *this;
  }
  Policy(Policy&&) noexcept = default;             ///< moves weights and workspaces
  Policy& operator=(Policy&&) noexcept = default;  ///< moves weights and workspaces

  /// The policy of an inference model in memory.
  explicit Policy(const Model<D, float>& model) : Policy() {
    encoder_params_ = model.model_params().head(Encoder::param_count);
    policy_params_ = model.policy_params();
  }

  /// The same in `precision` (see set_precision).
  Policy(const Model<D, float>& model, nn::Precision precision) : Policy(model) { set_precision(precision); }

  /// Loads the policy of an exported model (bmpc::export_policy, bmpc-train's
  /// policy.bin) or of a training checkpoint. Throws CheckpointError naming the file
  /// and the reason for a missing, corrupt or mismatched file.
  static Policy load(const std::filesystem::path& path) { return load(io::CheckpointReader(path)); }

  /// Loads the policy from file bytes already read and validated by `in`.
  static Policy load(const io::CheckpointReader& in) {
    in.require_layout(D, sizeof(float));
    Policy p;
    io::check_state(in, p);
    io::read_state(in, p);
    return p;
  }

  /// Computes act()'s products in `precision` from now on (allocates; call it before the
  /// control loop). In bf16 the weights are converted here (again after weights are read
  /// into this object by other means than copying a Policy), and read at half the bytes
  /// (on AVX512-BF16 where the CPU has it, emulated otherwise: nn/bf16.hpp).
  void set_precision(nn::Precision precision) {
    precision_ = precision;
    encoder_ws_ = encoder_.make_workspace(1, precision);
    policy_ws_ = policy_.make_workspace(1, precision);
    if (precision == nn::Precision::bf16) {
      Encoder::to_bf16(encoder_params_.data(), encoder_bf16_);
      PolicyNet::to_bf16(policy_params_.data(), policy_bf16_);
    } else {
      encoder_bf16_ = {};
      policy_bf16_ = {};
    }
  }
  /// The precision of act()'s products (fp32 unless set_precision said otherwise).
  nn::Precision precision() const noexcept { return precision_; }

  /// The action for `obs`: tanh(μ_raw) of the policy at encoder(obs). A non-finite
  /// observation, or finite weights whose forward overflows, gives the zero action
  /// (counted in rejected()): a controller keeps running where the training agent's
  /// act() throws NumericError. Allocates nothing.
  BMPC_NONBLOCKING const Action& act(const Obs& obs) noexcept {
    if (!obs.allFinite()) {
      action_.setZero();
      ++rejected_;
      return action_;
    }
    const bool bf16 = precision_ == nn::Precision::bf16;
    encoder_.forward(encoder_params_.data(), obs, z_, encoder_ws_, bf16 ? &encoder_bf16_ : nullptr);
    policy_.forward(policy_params_.data(), z_, out_, policy_ws_, bf16 ? &policy_bf16_ : nullptr);
    policy_head::mean_action<D.action>(out_, action_);
    if (!action_.allFinite()) {
      action_.setZero();
      ++rejected_;
    }
    return action_;
  }

  /// Calls of act() that returned the zero action (a non-finite observation or action).
  long rejected() const noexcept { return rejected_; }

  /// Bytes this object holds on the heap and inline: weights (in bf16 also their bf16
  /// form) and workspaces.
  std::size_t resident_bytes() const noexcept {
    auto arena = [](const nn::Arena<float>& a) { return static_cast<std::size_t>(a.size()) * sizeof(float); };
    std::size_t packed = 0;
    for (const auto& w : encoder_bf16_) packed += static_cast<std::size_t>(w.bytes());
    for (const auto& w : policy_bf16_) packed += static_cast<std::size_t>(w.bytes());
    return sizeof(*this) + arena(encoder_params_) + arena(policy_params_) + arena(encoder_ws_.ping) +
           arena(encoder_ws_.pong) + arena(policy_ws_.ping) + arena(policy_ws_.pong) +
           sizeof(float) * static_cast<std::size_t>(z_.size() + out_.size()) + packed;
  }

  /// The state: the encoder's and the policy's weights, under the inference model's
  /// section names, so that exported files and checkpoints both load.
  template <typename V>
  void visit_state(V&& v) {
    visit_state_of(*this, v);
  }
  /// The state, read only.
  template <typename V>
  void visit_state(V&& v) const {
    visit_state_of(*this, v);
  }

 private:
  template <typename Self, typename V>
  static void visit_state_of(Self& self, V& v) {
    v.tensor("model.encoder", state::span(self.encoder_params_), Check::finite, Kind::trainable);
    v.tensor("model.policy", state::span(self.policy_params_), Check::finite, Kind::trainable);
  }

  Encoder encoder_;
  PolicyNet policy_;
  nn::Arena<float> encoder_params_, policy_params_;
  typename Encoder::Workspace encoder_ws_;
  typename PolicyNet::Workspace policy_ws_;
  nn::Batch<float, D.latent> z_;
  nn::Batch<float, 2 * D.action> out_;
  Action action_;
  long rejected_ = 0;
  nn::Precision precision_ = nn::Precision::fp32;
  typename Encoder::Bf16Layers encoder_bf16_;
  typename PolicyNet::Bf16Layers policy_bf16_;
};

}  // namespace bmpc
