#pragma once
/// \file
/// \brief What is done to a whole parameter arena: Adam, gradient zeroing, global-norm
/// clipping, Polyak averaging. All of it is a flat loop over arenas that share one
/// layout (see Mlp), or over any segment of such an arena.

#include <Eigen/Core>
#include <cmath>
#include <cstdint>
#include <initializer_list>

#include "bmpc/core/error.hpp"
#include "bmpc/core/macros.hpp"
#include "bmpc/nn/tensor.hpp"

namespace bmpc::nn {

/// A writable view of an arena or of a segment of one.
template <typename S>
using ArenaRef = Eigen::Ref<Arena<S>>;
/// A read-only view of an arena or of a segment of one.
template <typename S>
using ConstArenaRef = Eigen::Ref<const Arena<S>>;

/// \brief Adam hyperparameters (Kingma and Ba, 2015), PyTorch's update form, no weight
/// decay. docs/algorithm.md §3.3: lr 3e-4, β = (0.9, 0.999), eps 1e-8 (1e-5 for the policy).
struct AdamConfig {
  double lr = 3e-4;      ///< learning rate
  double beta1 = 0.9;    ///< β₁, decay of the first moment
  double beta2 = 0.999;  ///< β₂, decay of the second moment
  double eps = 1e-8;     ///< added to the bias-corrected √v

  /// Throws ConfigError unless lr is finite and ≥ 0, β₁ and β₂ are in [0, 1) and eps > 0.
  void validate() const {
    if (!(lr >= 0.0) || !std::isfinite(lr)) throw ConfigError("AdamConfig: lr must be finite and >= 0");
    if (!(beta1 >= 0.0 && beta1 < 1.0)) throw ConfigError("AdamConfig: beta1 must be in [0, 1)");
    if (!(beta2 >= 0.0 && beta2 < 1.0)) throw ConfigError("AdamConfig: beta2 must be in [0, 1)");
    if (!(eps > 0.0)) throw ConfigError("AdamConfig: eps must be > 0");
  }
};

/// \brief Adam's state for one parameter group: the moments, in the group's layout, and
/// the step count. Groups with their own lr / eps each have an AdamConfig and an AdamState.
/// \tparam S scalar type
template <typename S>
struct AdamState {
  Arena<S> exp_avg;     ///< first moment m
  Arena<S> exp_avg_sq;  ///< second moment v
  std::int64_t step = 0;  ///< steps taken, t

  /// Zero moments for `size` parameters, step 0.
  explicit AdamState(Index size = 0)
      : exp_avg(Arena<S>::Zero(size)), exp_avg_sq(Arena<S>::Zero(size)) {}
  /// Number of parameters in the group.
  Index size() const { return exp_avg.size(); }
  /// Zeroes the moments and the step count.
  void reset() {
    exp_avg.setZero();
    exp_avg_sq.setZero();
    step = 0;
  }
};

/// \brief One Adam step's scalars (the bias corrections of step t), so that a group's
/// parameters can take the step in parts, on several threads: adam_step is begin() and
/// apply() on the whole group.
/// \tparam S scalar type
template <typename S>
struct AdamStep {
  S step_size;        ///< lr / (1 - β₁ᵗ)
  S bias2_sqrt;       ///< √(1 - β₂ᵗ)
  S one_minus_beta1;  ///< 1 - β₁
  S beta2;            ///< β₂
  S one_minus_beta2;  ///< 1 - β₂
  S eps;              ///< eps

  /// Counts the step in `state` (t ← t + 1) and computes its scalars.
  static AdamStep begin(const AdamConfig& config, AdamState<S>& state) noexcept {
    ++state.step;
    const double t = static_cast<double>(state.step);
    return {static_cast<S>(config.lr / (1.0 - std::pow(config.beta1, t))),
            static_cast<S>(std::sqrt(1.0 - std::pow(config.beta2, t))),
            static_cast<S>(1.0 - config.beta1),
            static_cast<S>(config.beta2),
            static_cast<S>(1.0 - config.beta2),
            static_cast<S>(config.eps)};
  }

  /// The step on the group's elements [first, first + count):
  /// m ← m + (1-β₁)(g - m), v ← β₂ v + (1-β₂) g²,
  /// θ ← θ - (lr / (1-β₁ᵗ)) · m / (√v / √(1-β₂ᵗ) + eps).
  void apply(AdamState<S>& state, ArenaRef<S> params, ConstArenaRef<S> grads, Index first,
             Index count) const noexcept {
    auto m = state.exp_avg.segment(first, count).array();
    auto v = state.exp_avg_sq.segment(first, count).array();
    const auto g = grads.segment(first, count).array();
    m += one_minus_beta1 * (g - m);
    v = beta2 * v + one_minus_beta2 * g * g;
    params.segment(first, count).array() -= step_size * m / (v.sqrt() / bias2_sqrt + eps);
  }
};

/// One Adam step on a parameter group (AdamStep on all of it).
template <typename S>
void adam_step(const AdamConfig& config, AdamState<S>& state, ArenaRef<S> params,
               ConstArenaRef<S> grads) noexcept {
  BMPC_ASSERT(params.size() == state.size() && grads.size() == state.size(),
              "adam_step: parameter, gradient and state sizes differ");
  AdamStep<S>::begin(config, state).apply(state, params, grads, 0, state.size());
}

/// The global L2 norm over several gradient arenas (or segments).
template <typename S>
S global_norm(std::initializer_list<ConstArenaRef<S>> grads) noexcept {
  S sum = S(0);
  for (const auto& g : grads) sum += g.squaredNorm();
  return std::sqrt(sum);
}

/// The clip coefficient min(1, max_norm / (norm + eps)) that clip_grad_norm applies.
template <typename S>
S clip_coefficient(S norm, S max_norm, S eps = S(1e-6)) noexcept {
  const S coef = max_norm / (norm + eps);
  return coef < S(1) ? coef : S(1);
}

/// Global-norm clipping (docs/algorithm.md §3.3): scales every gradient by
/// min(1, max_norm / (‖g‖ + eps)), ‖g‖ the L2 norm over all of them. Returns ‖g‖
/// before clipping.
template <typename S>
S clip_grad_norm(std::initializer_list<ArenaRef<S>> grads, S max_norm,
                 S eps = S(1e-6)) noexcept {
  S sum = S(0);
  for (const auto& g : grads) sum += g.squaredNorm();
  const S norm = std::sqrt(sum);
  const S coef = clip_coefficient(norm, max_norm, eps);
  if (coef < S(1)) {
    for (auto g : grads) g *= coef;
  }
  return norm;
}

/// Polyak averaging of a target copy, θ̄ ← θ̄ + τ (θ - θ̄) (docs/algorithm.md §1.4, τ = 0.01).
template <typename S>
void polyak_update(ArenaRef<S> target, ConstArenaRef<S> source, S tau) noexcept {
  BMPC_ASSERT(target.size() == source.size(), "polyak_update: sizes differ");
  target += tau * (source - target);
}

}  // namespace bmpc::nn
