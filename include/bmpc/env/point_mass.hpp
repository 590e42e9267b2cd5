#pragma once
/// \file
/// \brief A small environment in plain C++ for tests and examples: a 2-D point mass
/// pushed by a bounded force towards the origin.
///
/// State: position p and velocity v in the plane; observation (p, v). Each step:
/// v ← 0.95 (v + 0.2 a), p ← p + 0.1 v, with the force a ∈ [-1, 1]² (clamped). Reward
/// exp(-4 ‖p‖²) ∈ (0, 1]: dense, 1 at the origin. Episodes start at rest from p
/// uniform in [-1, 1]² and are truncated after `episode_length` steps (default 50).

#include <algorithm>
#include <cmath>
#include <cstdint>

#include "bmpc/core/error.hpp"
#include "bmpc/env/environment.hpp"
#include "bmpc/math/random.hpp"

namespace bmpc {

/// \brief A 2-D point mass pushed towards the origin (dynamics and reward: see point_mass.hpp).
class PointMass {
 public:
  static constexpr int obs_dim = 4;     ///< observation (px, py, vx, vy)
  static constexpr int action_dim = 2;  ///< force (ax, ay), clamped to [-1, 1]

  /// Episodes of `episode_length` steps; throws ConfigError unless it is at least 1.
  explicit PointMass(int episode_length = 50) : episode_length_(episode_length) {
    if (episode_length < 1) throw ConfigError("PointMass: episode_length must be at least 1");
  }

  /// Steps after which an episode is truncated.
  int episode_length() const noexcept { return episode_length_; }

  /// Starts at rest from a position uniform in [-1, 1]² drawn from `seed`; returns (p, v).
  Observation<4> reset(std::uint64_t seed) {
    Rng rng(seed);
    px_ = 2.0 * rng.uniform() - 1.0;
    py_ = 2.0 * rng.uniform() - 1.0;
    vx_ = vy_ = 0.0;
    steps_ = 0;
    return observe();
  }

  /// One step of the dynamics; never terminates, truncates after episode_length() steps.
  StepResult<4> step(const ActionVector<2>& action) {
    const double ax = std::clamp(static_cast<double>(action(0)), -1.0, 1.0);
    const double ay = std::clamp(static_cast<double>(action(1)), -1.0, 1.0);
    vx_ = 0.95 * (vx_ + 0.2 * ax);
    vy_ = 0.95 * (vy_ + 0.2 * ay);
    px_ += 0.1 * vx_;
    py_ += 0.1 * vy_;
    ++steps_;
    StepResult<4> out;
    out.observation = observe();
    out.reward = std::exp(-4.0 * (px_ * px_ + py_ * py_));
    out.truncated = steps_ >= episode_length_;
    return out;
  }

  /// A hand-tuned PD controller, a = clamp(-3 p - 2 v): the reference for what a good
  /// policy achieves.
  ActionVector<2> pd_action() const {
    ActionVector<2> a;
    a(0) = static_cast<float>(std::clamp(-3.0 * px_ - 2.0 * vx_, -1.0, 1.0));
    a(1) = static_cast<float>(std::clamp(-3.0 * py_ - 2.0 * vy_, -1.0, 1.0));
    return a;
  }

 private:
  Observation<4> observe() const {
    Observation<4> o;
    o << static_cast<float>(px_), static_cast<float>(py_), static_cast<float>(vx_), static_cast<float>(vy_);
    return o;
  }

  int episode_length_;
  double px_ = 0, py_ = 0, vx_ = 0, vy_ = 0;
  int steps_ = 0;
};

static_assert(Environment<PointMass>);

}  // namespace bmpc
