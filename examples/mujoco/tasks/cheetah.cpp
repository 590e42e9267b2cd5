// cheetah-run (facts sheet §4.7).

#include <mujoco/mujoco.h>

#include "dmc/tolerance.hpp"
#include "tasks/factories.hpp"

namespace dmc::tasks {

namespace {

class CheetahRun final : public Task {
 public:
  explicit CheetahRun(TaskInfo info)
      : Task(std::move(info)), torso_velocity_(physics().sensor("torso_subtreelinvel")) {}

  // Legs anywhere in their ranges, then 2 s without control so the cheetah lands and
  // settles; the episode clock starts after that.
  void initialize_episode(bmpc::Rng& rng) override {
    randomize_limited_joints(rng, {"bthigh", "bshin", "bfoot", "fthigh", "fshin", "ffoot"});
    mjModel* m = physics().model();
    mjData* d = physics().data();
    mju_zero(d->ctrl, m->nu);
    for (int i = 0; i < 200; ++i) mj_step(m, d);
    d->time = 0.0;
  }

  // position = qpos without rootx (8), velocity = qvel (9).
  void observe(std::span<double> out) const override {
    const mjModel* m = physics().model();
    const mjData* d = physics().data();
    int k = 0;
    for (int i = 1; i < m->nq; ++i) out[k++] = d->qpos[i];
    for (int i = 0; i < m->nv; ++i) out[k++] = d->qvel[i];
  }

  // clip(v / 10, 0, 1) for the forward speed of the centre of mass.
  double reward() const override {
    return tolerance(physics().sensor_data(torso_velocity_)[0], {kRunSpeed, kInfinity}, kRunSpeed, Sigmoid::linear,
                     0.0);
  }

 private:
  static constexpr double kRunSpeed = 10.0;
  int torso_velocity_;
};

}  // namespace

std::unique_ptr<Task> cheetah_run(TaskInfo info) { return std::make_unique<CheetahRun>(std::move(info)); }

}  // namespace dmc::tasks
