// cartpole-balance and cartpole-swingup (facts sheet §4.2): the same model and the
// smooth reward, different initial states.

#include <algorithm>
#include <numbers>

#include "dmc/tolerance.hpp"
#include "tasks/factories.hpp"

namespace dmc::tasks {

namespace {

class Cartpole final : public Task {
 public:
  Cartpole(TaskInfo info, bool swing_up)
      : Task(std::move(info)), swing_up_(swing_up), pole_(physics().body("pole_1")) {}

  void initialize_episode(bmpc::Rng& rng) override {
    mjData* d = physics().data();
    if (swing_up_) {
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
    const mjData* d = physics().data();
    const double upright = (physics().body_rotation(pole_, 2, 2) + 1.0) / 2.0;
    const double centered = (1.0 + tolerance(d->qpos[0], {}, 2.0)) / 2.0;
    const double small_control = (4.0 + tolerance(d->ctrl[0], {}, 1.0, Sigmoid::quadratic, 0.0)) / 5.0;
    const double small_velocity = (1.0 + tolerance(d->qvel[1], {}, 5.0)) / 2.0;
    return upright * small_control * small_velocity * centered;
  }

 private:
  bool swing_up_;
  int pole_;
};

}  // namespace

std::unique_ptr<Task> cartpole_balance(TaskInfo info) { return std::make_unique<Cartpole>(std::move(info), false); }
std::unique_ptr<Task> cartpole_swingup(TaskInfo info) { return std::make_unique<Cartpole>(std::move(info), true); }

}  // namespace dmc::tasks
