#pragma once
/// \file
/// \brief The environment concept: what a simulator or robot wrapper must provide to be
/// trained on (see docs/environment.md), and the step result it returns.

#include <Eigen/Core>
#include <concepts>
#include <cstdint>

namespace bmpc {

/// An observation of `Dim` entries (float32, as DeepMind Control's, docs/algorithm.md §6.5).
template <int Dim>
using Observation = Eigen::Matrix<float, Dim, 1>;

/// An action of `Dim` entries in [-1, 1].
template <int Dim>
using ActionVector = Eigen::Matrix<float, Dim, 1>;

/// \brief What one environment step returns.
/// \tparam ObsDim observation size
template <int ObsDim>
struct StepResult {
  Observation<ObsDim> observation;  ///< the observation after the step
  double reward = 0.0;              ///< the reward of this step
  bool terminated = false;          ///< the episode ended in a terminal state
  bool truncated = false;           ///< the episode was cut (e.g. a time limit)
};

/// `E::obs_dim`: a positive compile-time observation size.
template <typename E>
concept HasObservationSize = requires {
  { E::obs_dim } -> std::convertible_to<int>;
} && (E::obs_dim > 0);

/// `E::action_dim`: a positive compile-time action size.
template <typename E>
concept HasActionSize = requires {
  { E::action_dim } -> std::convertible_to<int>;
} && (E::action_dim > 0);

/// `e.reset(seed)` starts an episode and returns its first observation.
template <typename E>
concept Resettable = HasObservationSize<E> && requires(E& e, std::uint64_t seed) {
  { e.reset(seed) } -> std::convertible_to<Observation<E::obs_dim>>;
};

/// `e.step(action)` applies an action in [-1, 1] and returns a StepResult.
template <typename E>
concept Steppable = HasObservationSize<E> && HasActionSize<E> &&
                    requires(E& e, const ActionVector<E::action_dim>& action) {
                      { e.step(action) } -> std::convertible_to<StepResult<E::obs_dim>>;
                    };

/// \brief An environment: compile-time sizes, a seeded reset and a step.
///
/// \code
/// struct MyRobot {
///   static constexpr int obs_dim = 8, action_dim = 2;
///   bmpc::Observation<8> reset(std::uint64_t seed);
///   bmpc::StepResult<8> step(const bmpc::ActionVector<2>& action);
/// };
/// \endcode
template <typename E>
concept Environment = HasObservationSize<E> && HasActionSize<E> && Resettable<E> && Steppable<E>;

/// Checks `E` at an algorithm's entry, one sentence per missing piece.
template <typename E>
constexpr bool check_environment() {
  static_assert(HasObservationSize<E>,
                "bmpc: the environment type needs `static constexpr int obs_dim` (positive); "
                "see docs/environment.md");
  static_assert(HasActionSize<E>,
                "bmpc: the environment type needs `static constexpr int action_dim` (positive); "
                "see docs/environment.md");
  static_assert(Resettable<E>,
                "bmpc: the environment type needs `Observation<obs_dim> reset(std::uint64_t seed)`; "
                "see docs/environment.md");
  static_assert(Steppable<E>,
                "bmpc: the environment type needs `StepResult<obs_dim> step(const "
                "ActionVector<action_dim>&)`; see docs/environment.md");
  return Environment<E>;
}

}  // namespace bmpc
