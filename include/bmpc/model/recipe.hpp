#pragma once
/// \file
/// \brief Learning recipes (docs/recipes.md): BMPC, TD-MPC2 and the BMPC paper's
/// ablation variants as settings of the same code. The value net and the number of
/// policies are compile-time (`recipe_dims`); everything else is a run-time switch
/// (`apply_recipe` in bmpc/agent/config.hpp).

#include <array>

#include "bmpc/core/dims.hpp"

namespace bmpc {

/// A recipe of docs/recipes.md §2.
enum class Recipe {
  bmpc,               ///< imitation (1b), on-policy model-based V target (3b): the default
  tdmpc2,             ///< max-Q policy (1a), Q-iteration (3a) with the min of two target members
  variant1,           ///< A by max-Q, B by imitation; A in the target, B guides the planner; (3a)
  variant2,           ///< as variant 1, A and B both guide the planner
  variant3,           ///< one policy by imitation, Q-iteration (3a) with min: the value ablation
  variant3_released,  ///< variant 3 as the BMPC code releases it: avg of two target members
};
/// The names of Recipe's values (configuration files, bmpc-train --recipe).
constexpr std::array<const char*, 6> names(Recipe) {
  return {"bmpc", "tdmpc2", "variant1", "variant2", "variant3", "variant3_released"};
}

/// How the value target is formed (docs/algorithm.md §3.1, docs/recipes.md §3.3).
enum class ValueTarget {
  model_based,  ///< (3b): r̂(ẑ_t, a) + γ mean V̄(d(ẑ_t, a)), a ~ π(ẑ_t)
  q_min,        ///< (3a): r_t + γ (1 − d_t) min(Q̄_i, Q̄_j)(ẑ_{t+1}, π(ẑ_{t+1}))
  q_avg,        ///< (3a) as released in the BMPC code: the average of the pair
};
/// The names of ValueTarget's values.
constexpr std::array<const char*, 3> names(ValueTarget) { return {"model_based", "q_min", "q_avg"}; }

/// How a policy learns (docs/recipes.md §1).
enum class PolicyObjective {
  imitation,  ///< (1b): KL to the planner's expert distribution (docs/algorithm.md §4)
  max_q,      ///< (1a): maximise Q / S plus the entropy bonus (docs/recipes.md §3.4)
};
/// The names of PolicyObjective's values.
constexpr std::array<const char*, 2> names(PolicyObjective) { return {"imitation", "max_q"}; }

/// The policy head's form (docs/algorithm.md §1.3, docs/recipes.md §3.2).
enum class HeadKind {
  bmpc,    ///< a = clamp(tanh(μ_raw) + σ ε, -1, 1), no log-probability correction
  tdmpc2,  ///< a = tanh(μ_raw + σ ε), with the tanh correction in the logged entropy
};
/// The names of HeadKind's values.
constexpr std::array<const char*, 2> names(HeadKind) { return {"bmpc", "tdmpc2"}; }

/// The compile-time shape of recipe `r` on sizes `d`: the value net (V or Q), its
/// ensemble size and the number of policies (docs/recipes.md §2). Variant 3 as released
/// keeps d.num_q (2 by default).
constexpr Dims recipe_dims(Dims d, Recipe r) {
  switch (r) {
    case Recipe::bmpc: d.value = ValueInput::state; d.num_policies = 1; break;
    case Recipe::tdmpc2:
    case Recipe::variant3: d.value = ValueInput::state_action; d.num_q = 5; d.num_policies = 1; break;
    case Recipe::variant1:
    case Recipe::variant2: d.value = ValueInput::state_action; d.num_q = 5; d.num_policies = 2; break;
    case Recipe::variant3_released: d.value = ValueInput::state_action; d.num_policies = 1; break;
  }
  return d;
}

}  // namespace bmpc
