// cartpole-balance and cartpole-swingup (facts sheet §4.2): the same model and the
// smooth reward, different initial states. cartpole-balance-episodic is the classic
// cart-pole of control textbooks on the same model: reward 1 per control step, and the
// episode ends when the pole leaves ±12° or the cart reaches the end of its rail.

#include <algorithm>
#include <cmath>
#include <numbers>

#include "dmc/tolerance.hpp"
#include "tasks/factories.hpp"

namespace dmc::tasks {

namespace {

enum class Variant { balance, swing_up, episodic };

// The episodic variant's limits: the pole's angle from upright and the cart's position
// (the slider's range is ±1.8 m).
constexpr double kAngleLimit = 12.0 * std::numbers::pi / 180.0;
constexpr double kRailLimit = 1.8;

class Cartpole final : public Task {
 public:
  Cartpole(TaskInfo info, Variant variant)
      : Task(std::move(info)), variant_(variant), pole_(physics().body("pole_1")) {}

  void initialize_episode(bmpc::Rng& rng) override {
    mjData* d = physics().data();
    if (variant_ == Variant::episodic) {
      // The classic reset: position, angle and both velocities uniform in [-0.05, 0.05].
      d->qpos[0] = uniform(rng, -0.05, 0.05);
      d->qpos[1] = uniform(rng, -0.05, 0.05);
      d->qvel[0] = uniform(rng, -0.05, 0.05);
      d->qvel[1] = uniform(rng, -0.05, 0.05);
      return;
    }
    if (variant_ == Variant::swing_up) {
      d->qpos[0] = 0.01 * rng.normal();
      d->qpos[1] = std::numbers::pi + 0.01 * rng.normal();
    } else {
      d->qpos[0] = uniform(rng, -0.1, 0.1);
      d->qpos[1] = uniform(rng, -0.034, 0.034);
    }
    d->qvel[0] = 0.01 * rng.normal();
    d->qvel[1] = 0.01 * rng.normal();
  }

  // position [x, R_zz, R_xz], velocity [ẋ, θ̇].
  void observe(std::span<double> out) const override {
    const mjData* d = physics().data();
    out[0] = d->qpos[0];
    out[1] = physics().body_rotation(pole_, 2, 2);
    out[2] = physics().body_rotation(pole_, 0, 2);
    out[3] = d->qvel[0];
    out[4] = d->qvel[1];
  }

  double reward() const override {
    if (variant_ == Variant::episodic) return 1.0;
    const mjData* d = physics().data();
    const double upright = (physics().body_rotation(pole_, 2, 2) + 1.0) / 2.0;
    const double centered = (1.0 + tolerance(d->qpos[0], {}, 2.0)) / 2.0;
    const double small_control = (4.0 + tolerance(d->ctrl[0], {}, 1.0, Sigmoid::quadratic, 0.0)) / 5.0;
    const double small_velocity = (1.0 + tolerance(d->qvel[1], {}, 5.0)) / 2.0;
    return upright * small_control * small_velocity * centered;
  }

  bool terminated() const override {
    if (variant_ != Variant::episodic) return false;
    const mjData* d = physics().data();
    return std::abs(d->qpos[1]) > kAngleLimit || std::abs(d->qpos[0]) >= kRailLimit;
  }

 private:
  Variant variant_;
  int pole_;
};

}  // namespace

std::unique_ptr<Task> cartpole_balance(TaskInfo info) { return std::make_unique<Cartpole>(std::move(info), Variant::balance); }
std::unique_ptr<Task> cartpole_swingup(TaskInfo info) { return std::make_unique<Cartpole>(std::move(info), Variant::swing_up); }
std::unique_ptr<Task> cartpole_balance_episodic(TaskInfo info) {
  return std::make_unique<Cartpole>(std::move(info), Variant::episodic);
}

}  // namespace dmc::tasks
