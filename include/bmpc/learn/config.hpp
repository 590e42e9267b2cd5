#pragma once
/// \file
/// \brief `LearnerConfig`: the hyperparameters of the model and policy update
/// (docs/algorithm.md §3, §4), kept out of model/ so that a deployed model reads
/// without them.

#include <cmath>
#include <string>

#include "bmpc/core/dims.hpp"
#include "bmpc/core/error.hpp"
#include "bmpc/model/config.hpp"
#include "bmpc/model/recipe.hpp"

namespace bmpc {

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

/// Why `config` cannot train a model of sizes `d`, or nullptr when it can: the value
/// target must match the value net (model-based for V, Q-iteration for Q), a max-Q
/// policy needs a Q ensemble, and Q-iteration has no TD horizon. A constant expression,
/// so that a recipe's sizes and switches can be checked together at compile time.
constexpr const char* recipe_mismatch(const Dims& d, const LearnerConfig& config) noexcept {
  const bool q_value = d.value == ValueInput::state_action;
  if (q_value && config.value_target == ValueTarget::model_based) {
    return "a Q(z, a) ensemble learns by Q-iteration: value_target must be q_min or q_avg";
  }
  if (!q_value && config.value_target != ValueTarget::model_based) {
    return "a V(z) ensemble learns the model-based target: value_target must be model_based";
  }
  if (config.value_target != ValueTarget::model_based && config.td_horizon != 1) {
    return "td_horizon applies to the model-based target only; keep it 1 for Q-iteration";
  }
  const PolicyObjective objectives[] = {config.objective, config.b_objective};
  for (int k = 0; k < d.num_policies; ++k) {
    if (!q_value && objectives[k] == PolicyObjective::max_q) {
      return "a max-Q policy needs a Q(z, a) ensemble (Dims::value = ValueInput::state_action)";
    }
  }
  return nullptr;
}

/// `c` with the learner's switches of recipe `r` (recipe_spec): the value target and
/// each policy's objective.
constexpr LearnerConfig recipe_learner(Recipe r, LearnerConfig c = {}) noexcept {
  const RecipeSpec spec = recipe_spec(r);
  c.value_target = spec.value_target;
  c.objective = spec.objective;
  c.b_objective = spec.b_objective;
  return c;
}

// Every recipe's shape fits its switches.
static_assert([] {
  for (int r = 0; r < static_cast<int>(names(Recipe{}).size()); ++r) {
    const Recipe recipe = static_cast<Recipe>(r);
    if (recipe_mismatch(recipe_dims(Dims{.obs = 1, .action = 1}, recipe), recipe_learner(recipe)) != nullptr) return false;
  }
  return true;
}(), "bmpc: a recipe's shape (recipe_dims) does not fit its switches (recipe_learner)");

}  // namespace bmpc
