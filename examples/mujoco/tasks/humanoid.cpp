// humanoid-stand, humanoid-walk and humanoid-run (facts sheet §4.10): one model, a reward
// that asks for the head high, the torso upright and small controls, and then either to
// keep still (stand) or to move at least 1 or 10 m/s in any horizontal direction.

#include <cmath>

#include "dmc/tolerance.hpp"
#include "tasks/factories.hpp"

namespace dmc::tasks {

namespace {

class Humanoid final : public Task {
 public:
  // move_speed 0 means stand.
  Humanoid(TaskInfo info, double move_speed)
      : Task(std::move(info)),
        move_speed_(move_speed),
        torso_(physics().body("torso")),
        head_(physics().body("head")),
        root_qpos_(physics().qpos_of("root")),
        com_velocity_(physics().sensor("torso_subtreelinvel")) {
    const char* extremities[] = {"left_hand", "left_foot", "right_hand", "right_foot"};
    for (int i = 0; i < 4; ++i) extremities_[i] = physics().body(extremities[i]);
  }

  // The free joint stays at (0, 0, 1.5) with a quaternion of four U[0, 1) entries,
  // normalised (dm_control's draw: not uniform over rotations, every entry >= 0), and
  // every hinge anywhere in its range; redrawn until nothing touches, velocities 0.
  void initialize_episode(bmpc::Rng& rng) override {
    mjtNum* quat = physics().data()->qpos + root_qpos_ + 3;
    draw_without_contacts([&] {
      double norm = 0.0;
      for (int i = 0; i < 4; ++i) {
        quat[i] = rng.uniform();
        norm += quat[i] * quat[i];
      }
      norm = std::sqrt(norm);
      for (int i = 0; i < 4; ++i) quat[i] /= norm;
      randomize_limited_joints(
          rng, {"abdomen_z",       "abdomen_y",       "abdomen_x",     "right_hip_x",    "right_hip_z",
                "right_hip_y",     "right_knee",      "right_ankle_y", "right_ankle_x",  "left_hip_x",
                "left_hip_z",      "left_hip_y",      "left_knee",     "left_ankle_y",   "left_ankle_x",
                "right_shoulder1", "right_shoulder2", "right_elbow",   "left_shoulder1", "left_shoulder2",
                "left_elbow"});
    });
  }

  // joint_angles = qpos[7:] (21), head_height (1), extremities (12: left hand, left foot,
  // right hand, right foot relative to the torso origin in torso axes), torso_vertical
  // (3: [R_zx, R_zy, R_zz]), com_velocity (3: subtreelinvel of the torso), velocity =
  // qvel (27).
  void observe(std::span<double> out) const override {
    const mjModel* m = physics().model();
    const mjData* d = physics().data();
    int k = 0;
    for (int i = 7; i < m->nq; ++i) out[k++] = d->qpos[i];
    out[k++] = head_height();
    const mjtNum* torso_pos = d->xpos + 3 * torso_;
    for (int body : extremities_) {
      const mjtNum* p = d->xpos + 3 * body;
      // Rᵀ (p − p_torso): column c of R is the torso's c-axis in world coordinates.
      for (int c = 0; c < 3; ++c) {
        double s = 0.0;
        for (int r = 0; r < 3; ++r) s += physics().body_rotation(torso_, r, c) * (p[r] - torso_pos[r]);
        out[k++] = s;
      }
    }
    for (int c = 0; c < 3; ++c) out[k++] = physics().body_rotation(torso_, 2, c);
    const mjtNum* v = physics().sensor_data(com_velocity_);
    for (int i = 0; i < 3; ++i) out[k++] = v[i];
    for (int i = 0; i < m->nv; ++i) out[k++] = d->qvel[i];
  }

  double reward() const override {
    const mjModel* m = physics().model();
    const mjData* d = physics().data();
    const double standing = tolerance(head_height(), {kStandHeight, kInfinity}, kStandHeight / 4.0);
    const double upright = tolerance(physics().body_rotation(torso_, 2, 2), {0.9, kInfinity}, 1.9, Sigmoid::linear, 0.0);
    double small_control = 0.0;
    for (int i = 0; i < m->nu; ++i) small_control += tolerance(d->ctrl[i], {}, 1.0, Sigmoid::quadratic, 0.0);
    small_control = (4.0 + small_control / m->nu) / 5.0;
    const mjtNum* v = physics().sensor_data(com_velocity_);
    if (move_speed_ == 0.0) {
      const double dont_move = (tolerance(v[0], {}, 2.0) + tolerance(v[1], {}, 2.0)) / 2.0;
      return small_control * standing * upright * dont_move;
    }
    const double speed = std::hypot(v[0], v[1]);
    const double move = tolerance(speed, {move_speed_, kInfinity}, move_speed_, Sigmoid::linear, 0.0);
    return small_control * standing * upright * (5.0 * move + 1.0) / 6.0;
  }

 private:
  static constexpr double kStandHeight = 1.4;  // of the head; margin a quarter of it

  double head_height() const { return physics().data()->xpos[3 * head_ + 2]; }

  double move_speed_;
  int torso_;
  int head_;
  int root_qpos_;
  int com_velocity_;
  int extremities_[4];
};

}  // namespace

std::unique_ptr<Task> humanoid_stand(TaskInfo info) { return std::make_unique<Humanoid>(std::move(info), 0.0); }
std::unique_ptr<Task> humanoid_walk(TaskInfo info) { return std::make_unique<Humanoid>(std::move(info), 1.0); }
std::unique_ptr<Task> humanoid_run(TaskInfo info) { return std::make_unique<Humanoid>(std::move(info), 10.0); }

}  // namespace dmc::tasks
