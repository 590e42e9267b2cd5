// cup-catch (facts sheet §4.6): swing the ball on its string into the cup.

#include <cmath>

#include "tasks/factories.hpp"

namespace dmc::tasks {

namespace {

class CupCatch final : public Task {
 public:
  explicit CupCatch(TaskInfo info)
      : Task(std::move(info)),
        ball_x_(physics().qpos_of("ball_x")),
        ball_z_(physics().qpos_of("ball_z")),
        ball_(physics().body("ball")),
        ball_geom_(physics().geom("ball")),
        target_(physics().site("target")) {}

  // The cup stays at rest; the ball starts anywhere in a box above and beside it that
  // does not touch the cup (the string is slack everywhere in that box).
  void initialize_episode(bmpc::Rng& rng) override {
    draw_without_contacts([&] {
      mjData* d = physics().data();
      d->qpos[ball_x_] = uniform(rng, -0.2, 0.2);
      d->qpos[ball_z_] = uniform(rng, 0.2, 0.5);
    });
  }

  // position = qpos [cup_x, cup_z, ball_x, ball_z], velocity = qvel in the same order.
  void observe(std::span<double> out) const override {
    const mjModel* m = physics().model();
    const mjData* d = physics().data();
    for (int i = 0; i < m->nq; ++i) out[i] = d->qpos[i];
    for (int i = 0; i < m->nv; ++i) out[m->nq + i] = d->qvel[i];
  }

  // 1 while the whole ball lies inside the target box in x and z (box half-size minus
  // ball radius, strictly).
  double reward() const override {
    const mjModel* m = physics().model();
    const mjData* d = physics().data();
    const double ball_radius = m->geom_size[3 * ball_geom_];
    for (int axis : {0, 2}) {
      const double offset = d->site_xpos[3 * target_ + axis] - d->xpos[3 * ball_ + axis];
      if (!(std::abs(offset) < m->site_size[3 * target_ + axis] - ball_radius)) return 0.0;
    }
    return 1.0;
  }

 private:
  int ball_x_, ball_z_, ball_, ball_geom_, target_;
};

}  // namespace

std::unique_ptr<Task> cup_catch(TaskInfo info) { return std::make_unique<CupCatch>(std::move(info)); }

}  // namespace dmc::tasks
