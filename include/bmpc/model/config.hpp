#pragma once
/// \file
/// \brief Run-time hyperparameters of the world model's update (spec §1, §3, §4). Every
/// default is the spec's; `validate()` rejects impossible values with a sentence.

#include <algorithm>
#include <cmath>
#include <string>

#include "bmpc/error.hpp"
#include "bmpc/math/gaussian.hpp"
#include "bmpc/nn/init.hpp"

namespace bmpc {

/// γ = clamp((frac - 1) / frac, 0.95, 0.995), frac = episode_length / 5 (spec §6).
inline double discount_from_episode_length(double episode_length) {
  if (!(episode_length > 0.0)) throw ConfigError("discount: episode length must be positive");
  const double frac = episode_length / 5.0;
  return std::clamp((frac - 1.0) / frac, 0.95, 0.995);
}

/// How the value ensemble is initialised (spec §1).
enum class ValueInit {
  spec,       ///< truncated normal, zeroed last layer (weight and bias): the default
  reference,  ///< PyTorch default U(±1/√fan_in), last weight zero, as the reference code
};

/// \brief Hyperparameters of the model and policy update.
struct ModelConfig {
  // Learning (spec §3).
  int horizon = 3;                 ///< H: rollout length of each training sequence
  int td_horizon = 1;              ///< N of the model-based TD target
  double discount = 0.99;          ///< γ; see discount_from_episode_length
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
  // Policy imitation (spec §4).
  double entropy_coef = 1e-4;      ///< weight of the scaled entropy in the policy loss
  double pi_adam_eps = 1e-5;       ///< Adam ε of the policy
  double pi_lr = 3e-4;             ///< Adam learning rate of the policy
  double pi_grad_clip_norm = 20.0; ///< global-norm clip of the policy gradient
  double scale_tau = 0.01;         ///< moving-average rate of the running KL scale
  // Networks (spec §1).
  double value_dropout = 0.01;     ///< dropout of each value net's first layer
  double vmin = -10.0;             ///< lower end of the two-hot support, symlog space
  double vmax = 10.0;              ///< upper end of the two-hot support, symlog space
  LogStdBounds log_std{-3.0, 1.0};          ///< acting, TD target and policy loss
  LogStdBounds explore_log_std{-2.0, 1.0};  ///< policy trajectories of reanalysis plans
  ValueInit value_init = ValueInit::spec;  ///< how the value ensemble is initialised

  /// Throws ConfigError naming the first value out of range.
  void validate() const {
    auto fail = [](const std::string& what) { throw ConfigError("ModelConfig: " + what); };
    auto positive = [&](double v, const char* name) {
      if (!(v > 0.0) || !std::isfinite(v)) fail(std::string(name) + " must be finite and > 0");
    };
    auto non_negative = [&](double v, const char* name) {
      if (!(v >= 0.0) || !std::isfinite(v)) fail(std::string(name) + " must be finite and >= 0");
    };
    if (horizon < 1) fail("horizon must be at least 1");
    if (td_horizon < 1) fail("td_horizon must be at least 1");
    if (!(discount > 0.0 && discount <= 1.0)) fail("discount must be in (0, 1]");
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
    if (!(vmin < vmax) || !std::isfinite(vmin) || !std::isfinite(vmax)) fail("need finite vmin < vmax");
    log_std.validate();
    explore_log_std.validate();
  }
};

}  // namespace bmpc
