// acrobot-swingup (facts sheet §4.3): bring the tip of an elbow-driven double pendulum
// to the target above it.

#include <cmath>
#include <numbers>

#include "dmc/tolerance.hpp"
#include "tasks/factories.hpp"

namespace dmc::tasks {

namespace {

class AcrobotSwingup final : public Task {
 public:
  explicit AcrobotSwingup(TaskInfo info)
      : Task(std::move(info)),
        upper_(physics().body("upper_arm")),
        lower_(physics().body("lower_arm")),
        tip_(physics().site("tip")),
        target_(physics().site("target")),
        shoulder_(physics().qpos_of("shoulder")),
        elbow_(physics().qpos_of("elbow")),
        shoulder_vel_(physics().qvel_of("shoulder")),
        elbow_vel_(physics().qvel_of("elbow")) {}

  // Both angles independent and uniform over the circle; velocities stay 0.
  void initialize_episode(bmpc::Rng& rng) override {
    mjData* d = physics().data();
    d->qpos[shoulder_] = uniform(rng, -std::numbers::pi, std::numbers::pi);
    d->qpos[elbow_] = uniform(rng, -std::numbers::pi, std::numbers::pi);
  }

  // orientations [R_xz upper, R_xz lower, R_zz upper, R_zz lower] (world, not relative),
  // velocity [shoulder, elbow].
  void observe(std::span<double> out) const override {
    const Physics& p = physics();
    out[0] = p.body_rotation(upper_, 0, 2);
    out[1] = p.body_rotation(lower_, 0, 2);
    out[2] = p.body_rotation(upper_, 2, 2);
    out[3] = p.body_rotation(lower_, 2, 2);
    out[4] = p.data()->qvel[shoulder_vel_];
    out[5] = p.data()->qvel[elbow_vel_];
  }

  // 1 within 0.2 m of the target, Gaussian fall-off (0.1 one metre further out).
  double reward() const override {
    const mjtNum* tip = physics().data()->site_xpos + 3 * tip_;
    const mjtNum* target = physics().data()->site_xpos + 3 * target_;
    const double dist = std::sqrt((tip[0] - target[0]) * (tip[0] - target[0]) +
                                  (tip[1] - target[1]) * (tip[1] - target[1]) +
                                  (tip[2] - target[2]) * (tip[2] - target[2]));
    return tolerance(dist, {0.0, 0.2}, 1.0);
  }

 private:
  int upper_, lower_, tip_, target_;
  int shoulder_, elbow_, shoulder_vel_, elbow_vel_;
};

}  // namespace

std::unique_ptr<Task> acrobot_swingup(TaskInfo info) { return std::make_unique<AcrobotSwingup>(std::move(info)); }

}  // namespace dmc::tasks
