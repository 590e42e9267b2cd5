#pragma once
/// \file
/// \brief Run-time settings of the inference model (`ModelConfig`: what the weights
/// mean; the learner's are in bmpc/learn/config.hpp). Every default is
/// docs/algorithm.md's; `validate()` rejects impossible values with a sentence, and
/// `visit_fields()` names every field once for configuration files, checkpoints and
/// command lines.

#include <algorithm>
#include <array>
#include <cmath>

#include "bmpc/core/error.hpp"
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

}  // namespace bmpc
