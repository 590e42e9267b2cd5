#pragma once
/// \file
/// \brief Learning recipes (docs/recipes.md): BMPC, TD-MPC2 and the BMPC paper's
/// ablation variants as settings of the same code, each written once (`recipe_spec`):
/// the value net and the number of policies are compile-time (`recipe_dims`), everything
/// else is a run-time switch (`apply_recipe` in bmpc/agent/config.hpp).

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

/// \brief Everything recipe `r` sets, in one place (docs/recipes.md §2): the compile-time
/// shape (the value net, its ensemble size, the number of policies) and the run-time
/// switches. recipe_dims reads the shape, apply_recipe (bmpc/agent/config.hpp) the
/// switches, so a recipe is never applied by halves.
struct RecipeSpec {
  ValueInput value = ValueInput::state;  ///< V(z) or Q(z, a)
  int num_q = 0;                         ///< value-ensemble size; 0 keeps the Dims' (2 by default)
  int num_policies = 1;                  ///< network policies
  ValueTarget value_target = ValueTarget::model_based;       ///< how the value target is formed
  PolicyObjective objective = PolicyObjective::imitation;    ///< how policy A learns
  PolicyObjective b_objective = PolicyObjective::imitation;  ///< how policy B learns
  HeadKind head = HeadKind::bmpc;        ///< policy A's head (policy B keeps BMPC's)
  int b_pi_slots_divisor = 0;            ///< the planner's policy slots for B: 0 none, else num_pi_trajs / this
};

/// The spec of recipe `r`. The open points take the proposed defaults: Variants 1 and 2
/// evaluate the terminal value at policy A, whose head is TD-MPC2's; Variant 2 splits the
/// policy slots 12 + 12.
constexpr RecipeSpec recipe_spec(Recipe r) {
  constexpr ValueInput q = ValueInput::state_action;
  switch (r) {
    case Recipe::bmpc: return {};
    case Recipe::tdmpc2:
      return {.value = q, .num_q = 5, .value_target = ValueTarget::q_min, .objective = PolicyObjective::max_q,
              .head = HeadKind::tdmpc2};
    case Recipe::variant1:
    case Recipe::variant2:
      return {.value = q, .num_q = 5, .num_policies = 2, .value_target = ValueTarget::q_min,
              .objective = PolicyObjective::max_q, .head = HeadKind::tdmpc2,
              .b_pi_slots_divisor = r == Recipe::variant1 ? 1 : 2};
    case Recipe::variant3: return {.value = q, .num_q = 5, .value_target = ValueTarget::q_min};
    case Recipe::variant3_released: return {.value = q, .value_target = ValueTarget::q_avg};
  }
  return {};
}

/// The compile-time shape of recipe `r` on sizes `d`: the value net (V or Q), its
/// ensemble size and the number of policies.
constexpr Dims recipe_dims(Dims d, Recipe r) {
  const RecipeSpec spec = recipe_spec(r);
  d.value = spec.value;
  if (spec.num_q != 0) d.num_q = spec.num_q;
  d.num_policies = spec.num_policies;
  return d;
}

}  // namespace bmpc
