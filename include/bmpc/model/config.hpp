#pragma once
/// \file
/// \brief Run-time settings of the inference model (`ModelConfig`: what the weights
/// mean) and of the learner (`LearnerConfig`: how they are trained). Every default is
/// docs/algorithm.md's; `validate()` rejects impossible values with a sentence, and
/// `visit_fields()` names every field once for configuration files, checkpoints and
/// command lines.

#include <algorithm>
#include <array>
#include <cmath>
#include <string>

#include "bmpc/error.hpp"
#include "bmpc/math/gaussian.hpp"

namespace bmpc {

/// γ = clamp((frac - 1) / frac, 0.95, 0.995), frac = episode_length / 5 (docs/algorithm.md §6.1).
inline double discount_from_episode_length(double episode_length) {
  if (!(episode_length > 0.0)) throw ConfigError("discount: episode length must be positive");
  const double frac = episode_length / 5.0;
  return std::clamp((frac - 1.0) / frac, 0.95, 0.995);
}

/// How the value ensemble is initialised (docs/algorithm.md §1.4).
enum class ValueInit {
  spec,       ///< truncated normal, zeroed last layer (weight and bias): the default
  reference,  ///< PyTorch default U(±1/√fan_in), last weight zero, as the reference code
};
/// The names of ValueInit's values, in declaration order (configuration files).
constexpr std::array<const char*, 2> names(ValueInit) { return {"spec", "reference"}; }

/// \brief What the inference model's weights mean: the discount of its value, the
/// two-hot support of rewards and values, and the policy head's log-std bounds. It
/// travels with the weights (checkpoints and exported files) and is read by the
/// planner and the learner alike, so each of these settings exists once.
struct ModelConfig {
  /// γ of the value function and of the planner's returns; -1: derived from the
  /// episode length by AgentConfig::resolved() (docs/algorithm.md §6.1).
  double discount = -1.0;
  double vmin = -10.0;  ///< lower end of the two-hot support, symlog space
  double vmax = 10.0;   ///< upper end of the two-hot support, symlog space
  LogStdBounds log_std{-3.0, 1.0};          ///< acting, TD target and policy loss
  LogStdBounds explore_log_std{-2.0, 1.0};  ///< the policy slots of reanalysis plans

  /// Calls v.field(name, member, help) for every setting.
  template <typename V>
  void visit_fields(V&& v) {
    v.field("discount", discount, "discount of the value and the planner's returns; -1: from the episode length");
    v.field("vmin", vmin, "lower end of the two-hot support (symlog space)");
    v.field("vmax", vmax, "upper end of the two-hot support (symlog space)");
    v.field("log_std_min", log_std.lo, "least log-std of the policy (acting, TD target, loss)");
    v.field("log_std_max", log_std.hi, "largest log-std of the policy");
    v.field("explore_log_std_min", explore_log_std.lo, "least log-std of the policy in reanalysis plans");
    v.field("explore_log_std_max", explore_log_std.hi, "largest log-std of the policy in reanalysis plans");
  }

  /// Throws ConfigError naming the first value out of range.
  void validate() const {
    if (!(discount > 0.0 && discount <= 1.0)) {
      throw ConfigError("ModelConfig: discount must be in (0, 1] (AgentConfig derives it from the episode length)");
    }
    if (!(vmin < vmax) || !std::isfinite(vmin) || !std::isfinite(vmax)) {
      throw ConfigError("ModelConfig: need finite vmin < vmax");
    }
    log_std.validate();
    explore_log_std.validate();
  }

  /// Equal when every setting is.
  friend bool operator==(const ModelConfig&, const ModelConfig&) = default;
};

/// \brief Hyperparameters of the model and policy update (docs/algorithm.md §3, §4).
struct LearnerConfig {
  // Model learning (§3).
  int td_horizon = 1;              ///< N of the model-based TD target
  double rho = 0.5;                ///< temporal weight ρ^t
  double consistency_coef = 20.0;  ///< c_cons: weight of the consistency loss
  double reward_coef = 0.1;        ///< c_rew: weight of the reward loss
  double value_coef = 0.1;         ///< c_val: weight of the value loss
  double lr = 3e-4;                ///< Adam learning rate of the model
  double enc_lr_scale = 0.3;       ///< the encoder's learning rate is lr · enc_lr_scale
  double adam_beta1 = 0.9;         ///< Adam β1 (model and policy)
  double adam_beta2 = 0.999;       ///< Adam β2 (model and policy)
  double adam_eps = 1e-8;          ///< Adam ε of the model
  double grad_clip_norm = 20.0;    ///< global-norm clip of the model gradient
  double tau = 0.01;               ///< Polyak rate of the target value nets
  double value_dropout = 0.01;     ///< dropout of each value net's first layer (training only)
  ValueInit value_init = ValueInit::spec;  ///< how the value ensemble is initialised
  // Policy imitation (§4).
  double entropy_coef = 1e-4;      ///< weight of the scaled entropy in the policy loss
  double pi_lr = 3e-4;             ///< Adam learning rate of the policy
  double pi_adam_eps = 1e-5;       ///< Adam ε of the policy
  double pi_grad_clip_norm = 20.0; ///< global-norm clip of the policy gradient
  double scale_tau = 0.01;         ///< moving-average rate of the running KL scale

  /// Calls v.field(name, member, help) for every setting.
  template <typename V>
  void visit_fields(V&& v) {
    v.field("td_horizon", td_horizon, "imagined steps of the model-based TD target");
    v.field("rho", rho, "temporal weight rho^t of the losses");
    v.field("consistency_coef", consistency_coef, "weight of the latent consistency loss");
    v.field("reward_coef", reward_coef, "weight of the reward loss");
    v.field("value_coef", value_coef, "weight of the value loss");
    v.field("lr", lr, "Adam learning rate of the world model");
    v.field("enc_lr_scale", enc_lr_scale, "the encoder learns at lr times this");
    v.field("adam_beta1", adam_beta1, "Adam beta1 (model and policy)");
    v.field("adam_beta2", adam_beta2, "Adam beta2 (model and policy)");
    v.field("adam_eps", adam_eps, "Adam epsilon of the model");
    v.field("grad_clip_norm", grad_clip_norm, "global-norm clip of the model gradient");
    v.field("tau", tau, "Polyak rate of the target value ensemble");
    v.field("value_dropout", value_dropout, "dropout of each value net's first layer");
    v.field("value_init", value_init, "initialisation of the value ensemble: spec or reference");
    v.field("entropy_coef", entropy_coef, "weight of the scaled entropy in the policy loss");
    v.field("pi_lr", pi_lr, "Adam learning rate of the policy");
    v.field("pi_adam_eps", pi_adam_eps, "Adam epsilon of the policy");
    v.field("pi_grad_clip_norm", pi_grad_clip_norm, "global-norm clip of the policy gradient");
    v.field("scale_tau", scale_tau, "moving-average rate of the running KL scale");
  }

  /// Throws ConfigError naming the first value out of range.
  void validate() const {
    auto fail = [](const std::string& what) { throw ConfigError("LearnerConfig: " + what); };
    auto positive = [&](double v, const char* name) {
      if (!(v > 0.0) || !std::isfinite(v)) fail(std::string(name) + " must be finite and > 0");
    };
    auto non_negative = [&](double v, const char* name) {
      if (!(v >= 0.0) || !std::isfinite(v)) fail(std::string(name) + " must be finite and >= 0");
    };
    if (td_horizon < 1) fail("td_horizon must be at least 1");
    if (!(rho > 0.0 && rho <= 1.0)) fail("rho must be in (0, 1]");
    non_negative(consistency_coef, "consistency_coef");
    non_negative(reward_coef, "reward_coef");
    non_negative(value_coef, "value_coef");
    non_negative(entropy_coef, "entropy_coef");
    non_negative(lr, "lr");
    non_negative(pi_lr, "pi_lr");
    positive(enc_lr_scale, "enc_lr_scale");
    if (!(adam_beta1 >= 0.0 && adam_beta1 < 1.0)) fail("adam_beta1 must be in [0, 1)");
    if (!(adam_beta2 >= 0.0 && adam_beta2 < 1.0)) fail("adam_beta2 must be in [0, 1)");
    positive(adam_eps, "adam_eps");
    positive(pi_adam_eps, "pi_adam_eps");
    positive(grad_clip_norm, "grad_clip_norm");
    positive(pi_grad_clip_norm, "pi_grad_clip_norm");
    if (!(tau > 0.0 && tau <= 1.0)) fail("tau must be in (0, 1]");
    if (!(scale_tau > 0.0 && scale_tau <= 1.0)) fail("scale_tau must be in (0, 1]");
    if (!(value_dropout >= 0.0 && value_dropout < 1.0)) fail("value_dropout must be in [0, 1)");
  }

  /// Equal when every setting is.
  friend bool operator==(const LearnerConfig&, const LearnerConfig&) = default;
};

}  // namespace bmpc
