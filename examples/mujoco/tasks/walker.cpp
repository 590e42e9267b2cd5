// walker-stand, walker-walk and walker-run (facts sheet §4.8): one model, a reward that
// asks to stand tall and upright and, for walk and run, to move forward.

#include <numbers>

#include "dmc/tolerance.hpp"
#include "tasks/factories.hpp"

namespace dmc::tasks {

namespace {

class Walker final : public Task {
 public:
  // move_speed 0 means stand.
  Walker(TaskInfo info, double move_speed)
      : Task(std::move(info)),
        move_speed_(move_speed),
        torso_(physics().body("torso")),
        torso_velocity_(physics().sensor("torso_subtreelinvel")) {
    const char* parts[] = {"torso", "right_thigh", "right_leg", "right_foot", "left_thigh", "left_leg", "left_foot"};
    for (int i = 0; i < 7; ++i) parts_[i] = physics().body(parts[i]);
  }

  // Any pitch, even upside down, and legs anywhere in range; no contact check, so the
  // walker may start in the floor's way and falls from 1.3 m.
  void initialize_episode(bmpc::Rng& rng) override {
    physics().data()->qpos[physics().qpos_of("rooty")] = uniform(rng, -std::numbers::pi, std::numbers::pi);
    randomize_limited_joints(rng, {"right_hip", "right_knee", "right_ankle", "left_hip", "left_knee", "left_ankle"});
  }

  // orientations [R_xx, R_xz] per part (14), torso height (1), qvel (9).
  void observe(std::span<double> out) const override {
    int k = 0;
    for (int body : parts_) {
      out[k++] = physics().body_rotation(body, 0, 0);
      out[k++] = physics().body_rotation(body, 0, 2);
    }
    out[k++] = torso_height();
    const mjData* d = physics().data();
    for (int i = 0; i < physics().model()->nv; ++i) out[k++] = d->qvel[i];
  }

  double reward() const override {
    const double standing = tolerance(torso_height(), {kStandHeight, kInfinity}, kStandHeight / 2.0);
    const double upright = (1.0 + physics().body_rotation(torso_, 2, 2)) / 2.0;
    const double stand_reward = (3.0 * standing + upright) / 4.0;
    if (move_speed_ == 0.0) return stand_reward;
    const double move = tolerance(physics().sensor_data(torso_velocity_)[0], {move_speed_, kInfinity},
                                  move_speed_ / 2.0, Sigmoid::linear, 0.5);
    return stand_reward * (5.0 * move + 1.0) / 6.0;
  }

 private:
  static constexpr double kStandHeight = 1.2;

  double torso_height() const { return physics().data()->xpos[3 * torso_ + 2]; }

  double move_speed_;
  int torso_;
  int torso_velocity_;
  int parts_[7];
};

}  // namespace

std::unique_ptr<Task> walker_stand(TaskInfo info) { return std::make_unique<Walker>(std::move(info), 0.0); }
std::unique_ptr<Task> walker_walk(TaskInfo info) { return std::make_unique<Walker>(std::move(info), 1.0); }
std::unique_ptr<Task> walker_run(TaskInfo info) { return std::make_unique<Walker>(std::move(info), 8.0); }

}  // namespace dmc::tasks
