// pendulum-swingup (facts sheet §4.1).

#include <cmath>
#include <numbers>

#include "dmc/tolerance.hpp"
#include "tasks/factories.hpp"

namespace dmc::tasks {

namespace {

class PendulumSwingup final : public Task {
 public:
  explicit PendulumSwingup(TaskInfo info) : Task(std::move(info)), pole_(physics().body("pole")) {}

  void initialize_episode(bmpc::Rng& rng) override {
    physics().data()->qpos[0] = uniform(rng, -std::numbers::pi, std::numbers::pi);
  }

  // orientation [R_zz, R_xz] = [cos θ, sin θ], velocity [θ̇].
  void observe(std::span<double> out) const override {
    out[0] = physics().body_rotation(pole_, 2, 2);
    out[1] = physics().body_rotation(pole_, 0, 2);
    out[2] = physics().data()->qvel[0];
  }

  // 1 within 8° of upright.
  double reward() const override {
    return tolerance(physics().body_rotation(pole_, 2, 2), {std::cos(8.0 * std::numbers::pi / 180.0), 1.0});
  }

 private:
  int pole_;
};

}  // namespace

std::unique_ptr<Task> pendulum_swingup(TaskInfo info) { return std::make_unique<PendulumSwingup>(std::move(info)); }

}  // namespace dmc::tasks
