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
#include "bmpc/model/recipe.hpp"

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

/// \brief A policy's head: its form and its log-std bounds (docs/algorithm.md §1.3).
struct PolicyHead {
  HeadKind kind = HeadKind::bmpc;           ///< BMPC's clamped head or TD-MPC2's tanh-squashed one
  LogStdBounds log_std{-3.0, 1.0};          ///< acting, TD target and policy loss
  LogStdBounds explore_log_std{-2.0, 1.0};  ///< the policy's slots in reanalysis plans

  /// The bounds of a sample: exploration bounds in reanalysis plans, else the acting ones.
  const LogStdBounds& bounds(bool explore) const noexcept { return explore ? explore_log_std : log_std; }
  /// Equal when every setting is.
  friend bool operator==(const PolicyHead&, const PolicyHead&) = default;
};

/// \brief What the inference model's weights mean: the discount of its value, the
/// two-hot support of rewards and values, the policy heads, and whether it predicts
/// terminations. It travels with the weights (checkpoints and exported files) and is
/// read by the planner and the learner alike, so each of these settings exists once.
struct ModelConfig {
  /// γ of the value function and of the planner's returns; -1: derived from the
  /// episode length by AgentConfig::resolved() (docs/algorithm.md §6.1).
  double discount = -1.0;
  double vmin = -10.0;  ///< lower end of the two-hot support, symlog space
  double vmax = 10.0;   ///< upper end of the two-hot support, symlog space
  PolicyHead policy;    ///< policy A: BMPC's head, log σ in [-3, 1], exploration [-2, 1]
  PolicyHead policy_b;  ///< policy B (models with two policies: Variants 1 and 2)
  /// A termination head, trained on the stored termination flags and used by the
  /// planner and the value target (docs/algorithm.md §8): tasks that end in a terminal state.
  bool episodic = false;

  /// The head of policy `k` (0: A, 1: B).
  const PolicyHead& head(int k) const noexcept { return k == 0 ? policy : policy_b; }

  /// Calls v.field(name, member, help) for every setting.
  template <typename V>
  void visit_fields(V&& v) {
    v.field("discount", discount, "discount of the value and the planner's returns; -1: from the episode length");
    v.field("vmin", vmin, "lower end of the two-hot support (symlog space)");
    v.field("vmax", vmax, "upper end of the two-hot support (symlog space)");
    v.field("head", policy.kind, "policy head: bmpc (clamped) or tdmpc2 (tanh-squashed)");
    v.field("log_std_min", policy.log_std.lo, "least log-std of the policy (acting, TD target, loss)");
    v.field("log_std_max", policy.log_std.hi, "largest log-std of the policy");
    v.field("explore_log_std_min", policy.explore_log_std.lo, "least log-std of the policy in reanalysis plans");
    v.field("explore_log_std_max", policy.explore_log_std.hi, "largest log-std of the policy in reanalysis plans");
    v.field("b_head", policy_b.kind, "head of the second policy (two-policy recipes)");
    v.field("b_log_std_min", policy_b.log_std.lo, "least log-std of the second policy");
    v.field("b_log_std_max", policy_b.log_std.hi, "largest log-std of the second policy");
    v.field("b_explore_log_std_min", policy_b.explore_log_std.lo, "least log-std of the second policy in reanalysis");
    v.field("b_explore_log_std_max", policy_b.explore_log_std.hi, "largest log-std of the second policy in reanalysis");
    v.field("episodic", episodic, "learn and plan with terminations (tasks that end in a terminal state)");
  }

  /// Throws ConfigError naming the first value out of range.
  void validate() const {
    if (!(discount > 0.0 && discount <= 1.0)) {
      throw ConfigError("ModelConfig: discount must be in (0, 1] (AgentConfig derives it from the episode length)");
    }
    if (!(vmin < vmax) || !std::isfinite(vmin) || !std::isfinite(vmax)) {
      throw ConfigError("ModelConfig: need finite vmin < vmax");
    }
    for (const PolicyHead* h : {&policy, &policy_b}) {
      h->log_std.validate();
      h->explore_log_std.validate();
    }
  }

  /// Equal when every setting is.
  friend bool operator==(const ModelConfig&, const ModelConfig&) = default;
};

/// \brief Hyperparameters of the model and policy update (docs/algorithm.md §3, §4).
struct LearnerConfig {
  // Model learning (§3).
  ValueTarget value_target = ValueTarget::model_based;  ///< (3b) for V; q_min or q_avg (3a) for Q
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
  double termination_coef = 1.0;   ///< weight of the termination loss (episodic models)
  // Policy learning (§4).
  PolicyObjective objective = PolicyObjective::imitation;    ///< how policy A learns
  PolicyObjective b_objective = PolicyObjective::imitation;  ///< how policy B learns (two-policy models)
  double entropy_coef = 1e-4;      ///< weight of the scaled entropy in the policy loss
  double pi_lr = 3e-4;             ///< Adam learning rate of the policy
  double pi_adam_eps = 1e-5;       ///< Adam ε of the policy
  double pi_grad_clip_norm = 20.0; ///< global-norm clip of the policy gradient
  double scale_tau = 0.01;         ///< moving-average rate of the running KL scale

  /// Calls v.field(name, member, help) for every setting.
  template <typename V>
  void visit_fields(V&& v) {
    v.field("value_target", value_target, "value target: model_based (V), q_min or q_avg (Q)");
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
    v.field("termination_coef", termination_coef, "weight of the termination loss (episodic models)");
    v.field("objective", objective, "how the policy learns: imitation or max_q");
    v.field("b_objective", b_objective, "how the second policy learns (two-policy recipes)");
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
    non_negative(termination_coef, "termination_coef");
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
