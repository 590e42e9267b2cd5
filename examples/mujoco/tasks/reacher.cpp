// reacher-easy and reacher-hard (facts sheet §4.4): the same arm, a target of radius
// 0.05 or 0.015 placed anew at every reset.

#include <cmath>
#include <numbers>

#include "dmc/tolerance.hpp"
#include "tasks/factories.hpp"

namespace dmc::tasks {

namespace {

class Reacher final : public Task {
 public:
  Reacher(TaskInfo info, double target_radius)
      : Task(std::move(info)),
        target_radius_(target_radius),
        target_(physics().geom("target")),
        finger_(physics().geom("finger")),
        shoulder_(physics().qpos_of("shoulder")),
        wrist_(physics().qpos_of("wrist")),
        shoulder_vel_(physics().qvel_of("shoulder")),
        wrist_vel_(physics().qvel_of("wrist")) {}

  // The target is a model geom, so its radius and place are model fields; the next
  // forward moves geom_xpos with them. Contacts are off, so geom_rbound can stay stale.
  void initialize_episode(bmpc::Rng& rng) override {
    mjModel* m = physics().model();
    m->geom_size[3 * target_] = target_radius_;
    physics().data()->qpos[shoulder_] = uniform(rng, -std::numbers::pi, std::numbers::pi);
    randomize_limited_joints(rng, {"wrist"});
    const double angle = uniform(rng, 0.0, 2.0 * std::numbers::pi);
    const double radius = uniform(rng, 0.05, 0.20);
    m->geom_pos[3 * target_ + 0] = radius * std::sin(angle);
    m->geom_pos[3 * target_ + 1] = radius * std::cos(angle);
  }

  // position [shoulder, wrist], to_target [x, y] (world), velocity [shoulder, wrist].
  void observe(std::span<double> out) const override {
    const mjData* d = physics().data();
    out[0] = d->qpos[shoulder_];
    out[1] = d->qpos[wrist_];
    out[2] = d->geom_xpos[3 * target_ + 0] - d->geom_xpos[3 * finger_ + 0];
    out[3] = d->geom_xpos[3 * target_ + 1] - d->geom_xpos[3 * finger_ + 1];
    out[4] = d->qvel[shoulder_vel_];
    out[5] = d->qvel[wrist_vel_];
  }

  // 1 while the fingertip sphere overlaps the target sphere (planar distance).
  double reward() const override {
    const mjModel* m = physics().model();
    const mjData* d = physics().data();
    const double dx = d->geom_xpos[3 * target_ + 0] - d->geom_xpos[3 * finger_ + 0];
    const double dy = d->geom_xpos[3 * target_ + 1] - d->geom_xpos[3 * finger_ + 1];
    const double radii = m->geom_size[3 * target_] + m->geom_size[3 * finger_];
    return tolerance(std::sqrt(dx * dx + dy * dy), {0.0, radii});
  }

 private:
  double target_radius_;
  int target_, finger_;
  int shoulder_, wrist_, shoulder_vel_, wrist_vel_;
};

}  // namespace

std::unique_ptr<Task> reacher_easy(TaskInfo info) { return std::make_unique<Reacher>(std::move(info), 0.05); }
std::unique_ptr<Task> reacher_hard(TaskInfo info) { return std::make_unique<Reacher>(std::move(info), 0.015); }

}  // namespace dmc::tasks
