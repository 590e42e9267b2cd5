// finger-spin (facts sheet §4.5): keep the spinner turning fast in the negative sense
// about its (0,-1,0) axis. Everything observed is read from the model's sensors.

#include <cmath>
#include <numbers>

#include "tasks/factories.hpp"

namespace dmc::tasks {

namespace {

class FingerSpin final : public Task {
 public:
  explicit FingerSpin(TaskInfo info)
      : Task(std::move(info)),
        proximal_(physics().sensor("proximal")),
        distal_(physics().sensor("distal")),
        proximal_vel_(physics().sensor("proximal_velocity")),
        distal_vel_(physics().sensor("distal_velocity")),
        hinge_vel_(physics().sensor("hinge_velocity")),
        tip_(physics().sensor("tip")),
        spinner_(physics().sensor("spinner")),
        touchtop_(physics().sensor("touchtop")),
        touchbottom_(physics().sensor("touchbottom")),
        tip_site_(physics().site("tip")),
        target_site_(physics().site("target")),
        hinge_dof_(physics().qvel_of("hinge")),
        hinge_qpos_(physics().qpos_of("hinge")) {}

  void initialize_episode(bmpc::Rng& rng) override {
    mjModel* m = physics().model();
    // Spin needs neither site drawn.
    m->site_rgba[4 * tip_site_ + 3] = 0.0f;
    m->site_rgba[4 * target_site_ + 3] = 0.0f;
    // Spin loosens the spinner (0.5 in the model) so that a flick keeps it turning.
    m->dof_damping[hinge_dof_] = 0.03;
    draw_without_contacts([&] {
      randomize_limited_joints(rng, {"proximal", "distal"});
      physics().data()->qpos[hinge_qpos_] = uniform(rng, -std::numbers::pi, std::numbers::pi);
    });
  }

  // position [proximal, distal, tip_x - spinner_x, tip_z - spinner_z],
  // velocity [proximal, distal, hinge], touch [ln(1 + top), ln(1 + bottom)].
  void observe(std::span<double> out) const override {
    const Physics& p = physics();
    const mjtNum* tip = p.sensor_data(tip_);
    const mjtNum* spinner = p.sensor_data(spinner_);
    out[0] = p.sensor_data(proximal_)[0];
    out[1] = p.sensor_data(distal_)[0];
    out[2] = tip[0] - spinner[0];
    out[3] = tip[2] - spinner[2];
    out[4] = p.sensor_data(proximal_vel_)[0];
    out[5] = p.sensor_data(distal_vel_)[0];
    out[6] = p.sensor_data(hinge_vel_)[0];
    out[7] = std::log1p(p.sensor_data(touchtop_)[0]);
    out[8] = std::log1p(p.sensor_data(touchbottom_)[0]);
  }

  // 1 while the spinner turns at 15 rad/s or faster in the negative sense.
  double reward() const override { return physics().sensor_data(hinge_vel_)[0] <= -15.0 ? 1.0 : 0.0; }

 private:
  int proximal_, distal_, proximal_vel_, distal_vel_, hinge_vel_, tip_, spinner_, touchtop_, touchbottom_;
  int tip_site_, target_site_, hinge_dof_, hinge_qpos_;
};

}  // namespace

std::unique_ptr<Task> finger_spin(TaskInfo info) { return std::make_unique<FingerSpin>(std::move(info)); }

}  // namespace dmc::tasks
