// hopper-stand and hopper-hop (facts sheet §4.9): one model; both rewards pay only
// while the torso is 0.6 to 2 m above the foot.

#include <cmath>
#include <numbers>

#include "dmc/tolerance.hpp"
#include "tasks/factories.hpp"

namespace dmc::tasks {

namespace {

class Hopper final : public Task {
 public:
  Hopper(TaskInfo info, bool hop)
      : Task(std::move(info)),
        hop_(hop),
        torso_(physics().body("torso")),
        foot_(physics().body("foot")),
        torso_velocity_(physics().sensor("torso_subtreelinvel")),
        touch_toe_(physics().sensor("touch_toe")),
        touch_heel_(physics().sensor("touch_heel")) {}

  // Any pitch and joints anywhere in range (the knee's range leaves out qpos0); no
  // contact check, the hopper falls from 1 m.
  void initialize_episode(bmpc::Rng& rng) override {
    physics().data()->qpos[physics().qpos_of("rooty")] = uniform(rng, -std::numbers::pi, std::numbers::pi);
    randomize_limited_joints(rng, {"waist", "hip", "knee", "ankle"});
  }

  // position = qpos without rootx (6), velocity = qvel (7), touch = ln(1 + force) (2).
  void observe(std::span<double> out) const override {
    const mjModel* m = physics().model();
    const mjData* d = physics().data();
    int k = 0;
    for (int i = 1; i < m->nq; ++i) out[k++] = d->qpos[i];
    for (int i = 0; i < m->nv; ++i) out[k++] = d->qvel[i];
    out[k++] = std::log1p(physics().sensor_data(touch_toe_)[0]);
    out[k++] = std::log1p(physics().sensor_data(touch_heel_)[0]);
  }

  double reward() const override {
    const mjModel* m = physics().model();
    const mjData* d = physics().data();
    // Centres of mass (xipos), not body origins.
    const double height = d->xipos[3 * torso_ + 2] - d->xipos[3 * foot_ + 2];
    const double standing = tolerance(height, {0.6, 2.0});
    if (hop_) {
      const double hopping =
          tolerance(physics().sensor_data(torso_velocity_)[0], {kHopSpeed, kInfinity}, kHopSpeed / 2.0,
                    Sigmoid::linear, 0.5);
      return standing * hopping;
    }
    double small_control = 0.0;
    for (int i = 0; i < m->nu; ++i) small_control += tolerance(d->ctrl[i], {}, 1.0, Sigmoid::quadratic, 0.0);
    small_control /= m->nu;
    return standing * (small_control + 4.0) / 5.0;
  }

 private:
  static constexpr double kHopSpeed = 2.0;

  bool hop_;
  int torso_;
  int foot_;
  int torso_velocity_;
  int touch_toe_;
  int touch_heel_;
};

}  // namespace

std::unique_ptr<Task> hopper_stand(TaskInfo info) { return std::make_unique<Hopper>(std::move(info), false); }
std::unique_ptr<Task> hopper_hop(TaskInfo info) { return std::make_unique<Hopper>(std::move(info), true); }

}  // namespace dmc::tasks
