// The humanoid against the facts sheet (§4.10, §5): its compiled bodies, joints,
// actuators and contact settings; its reset, observation layout and rewards at known
// states; and its contacts under random actions, within the solver's fixed buffers.

#include <catch2/catch.hpp>

#include <algorithm>
#include <cmath>
#include <numbers>
#include <string>
#include <vector>

#include "dmc/control_env.hpp"

namespace {

double degrees(double radians) { return radians * 180.0 / std::numbers::pi; }

std::string name_of(const mjModel* m, mjtObj type, int id) {
  const char* name = mj_id2name(m, type, id);
  return name ? name : "";
}

std::vector<double> observe(const dmc::Task& task) {
  std::vector<double> obs(static_cast<std::size_t>(task.info().obs_dim));
  task.observe(obs);
  return obs;
}

}  // namespace

TEST_CASE("the humanoid compiles with the facts sheet's bodies, masses and geoms") {
  auto task = dmc::make_task("humanoid-stand");
  const mjModel* m = task->physics().model();
  CHECK(m->nbody == 17);  // with the world
  CHECK(m->ngeom == 20);
  CHECK(m->njnt == 22);   // the free joint and 21 hinges
  struct Body {
    const char* name;
    double mass;
  };
  // Masses from density 1000; both sides the same.
  const Body bodies[] = {{"torso", 5.854},        {"head", 3.054},           {"lower_waist", 2.262},
                         {"pelvis", 6.616},       {"right_thigh", 4.752},    {"right_shin", 2.756},
                         {"right_foot", 1.131},   {"left_thigh", 4.752},     {"left_shin", 2.756},
                         {"left_foot", 1.131},    {"right_upper_arm", 1.661}, {"right_lower_arm", 0.9615},
                         {"right_hand", 0.2681},  {"left_upper_arm", 1.661}, {"left_lower_arm", 0.9615},
                         {"left_hand", 0.2681}};
  double sum = 0;
  for (const Body& b : bodies) {
    INFO(b.name);
    const int id = task->physics().body(b.name);
    CHECK(m->body_mass[id] == Approx(b.mass).epsilon(2e-4));  // the sheet's 4 digits
    sum += m->body_mass[id];
  }
  CHECK(sum == Approx(40.844).epsilon(1e-5));
  // Inertias: a sphere's is 2/5 m r² about every axis (head r 0.09, hands r 0.04); the
  // shin, one capsule along z, has (m_cylinder / 2 + 2/5 m_spheres) r² about its axis;
  // the left side equals the right.
  auto inertia = [&](const char* name, int axis) { return m->body_inertia[3 * task->physics().body(name) + axis]; };
  for (int a = 0; a < 3; ++a) {
    CHECK(inertia("head", a) == Approx(0.4 * 3.0536 * 0.09 * 0.09).epsilon(1e-3));
    CHECK(inertia("right_hand", a) == Approx(0.4 * 0.26808 * 0.04 * 0.04).epsilon(1e-3));
  }
  const double r = 0.049, cylinder = 1000 * std::numbers::pi * r * r * 0.3, spheres = 1000 * 4.0 / 3 * std::numbers::pi * r * r * r;
  CHECK(inertia("right_shin", 2) == Approx((cylinder / 2 + 0.4 * spheres) * r * r).epsilon(1e-6));
  for (const char* part : {"thigh", "shin", "foot", "upper_arm", "lower_arm", "hand"}) {
    INFO(part);
    const std::string right = std::string("right_") + part, left = std::string("left_") + part;
    for (int a = 0; a < 3; ++a) CHECK(inertia(left.c_str(), a) == Approx(inertia(right.c_str(), a)).epsilon(1e-9));
  }
  // At qpos 0 the head centre is at 1.69 m and the feet hang 0.24 m above the floor.
  task->physics().reset();
  const mjData* d = task->physics().data();
  CHECK(d->xpos[3 * task->physics().body("head") + 2] == Approx(1.69).epsilon(1e-9));
  CHECK(d->xpos[3 * task->physics().body("right_foot") + 2] == Approx(1.5 - 0.26 - 0.165 - 0.04 - 0.403 - 0.39).margin(1e-3));
  // Body parts: capsules and spheres of condim 1, friction 0.7, solref (0.015, 1), solimp
  // (0.9, 0.99, 0.003); the floor keeps MuJoCo's defaults.
  const int floor = task->physics().geom("floor");
  for (int g = 0; g < m->ngeom; ++g) {
    INFO(name_of(m, mjOBJ_GEOM, g));
    if (g == floor) {
      CHECK(m->geom_condim[g] == 3);
      CHECK(m->geom_friction[3 * g] == 1.0);
      CHECK(m->geom_solref[2 * g] == 0.02);
      CHECK(m->geom_solimp[5 * g + 1] == 0.95);
      continue;
    }
    CHECK((m->geom_type[g] == mjGEOM_CAPSULE || m->geom_type[g] == mjGEOM_SPHERE));
    CHECK(m->geom_condim[g] == 1);
    CHECK(m->geom_friction[3 * g] == 0.7);
    CHECK(m->geom_solref[2 * g] == 0.015);
    CHECK(m->geom_solref[2 * g + 1] == 1.0);
    CHECK(m->geom_solimp[5 * g] == 0.9);
    CHECK(m->geom_solimp[5 * g + 1] == 0.99);
    CHECK(m->geom_solimp[5 * g + 2] == 0.003);
    CHECK(m->geom_contype[g] == 1);
    CHECK(m->geom_conaffinity[g] == 1);
  }
  CHECK(m->geom_type[task->physics().geom("head")] == mjGEOM_SPHERE);
}

TEST_CASE("the humanoid's joints and motors are the facts sheet's, in its order") {
  auto task = dmc::make_task("humanoid-walk");
  const mjModel* m = task->physics().model();
  // The free joint first, with nothing on it.
  REQUIRE(m->jnt_type[0] == mjJNT_FREE);
  CHECK(m->jnt_qposadr[0] == 0);
  for (int i = 0; i < 6; ++i) {
    CHECK(m->dof_damping[i] == 0.0);
    CHECK(m->dof_armature[i] == 0.0);
  }
  CHECK(m->jnt_stiffness[0] == 0.0);
  struct Joint {
    const char* name;
    double lo, hi, damping, stiffness;
    double axis[3];  // before normalisation
  };
  const Joint joints[] = {
      {"abdomen_z", -45, 45, 5, 20, {0, 0, 1}},        {"abdomen_y", -75, 30, 5, 10, {0, 1, 0}},
      {"abdomen_x", -35, 35, 5, 10, {1, 0, 0}},        {"right_hip_x", -25, 5, 5, 10, {1, 0, 0}},
      {"right_hip_z", -60, 35, 5, 10, {0, 0, 1}},      {"right_hip_y", -110, 20, 5, 20, {0, 1, 0}},
      {"right_knee", -160, 2, 0.2, 1, {0, -1, 0}},     {"right_ankle_y", -50, 50, 0.2, 6, {0, 1, 0}},
      {"right_ankle_x", -50, 50, 0.2, 3, {1, 0, 0.5}}, {"left_hip_x", -25, 5, 5, 10, {-1, 0, 0}},
      {"left_hip_z", -60, 35, 5, 10, {0, 0, -1}},      {"left_hip_y", -120, 20, 5, 20, {0, 1, 0}},
      {"left_knee", -160, 2, 0.2, 1, {0, -1, 0}},      {"left_ankle_y", -50, 50, 0.2, 6, {0, 1, 0}},
      {"left_ankle_x", -50, 50, 0.2, 3, {1, 0, 0.5}},  {"right_shoulder1", -85, 60, 0.2, 1, {2, 1, 1}},
      {"right_shoulder2", -85, 60, 0.2, 1, {0, -1, 1}}, {"right_elbow", -90, 50, 0.2, 0, {0, -1, 1}},
      {"left_shoulder1", -60, 85, 0.2, 1, {2, -1, 1}}, {"left_shoulder2", -60, 85, 0.2, 1, {0, 1, 1}},
      {"left_elbow", -90, 50, 0.2, 0, {0, -1, -1}}};
  for (int k = 0; k < 21; ++k) {
    const Joint& j = joints[k];
    INFO(j.name);
    const int id = k + 1;
    REQUIRE(name_of(m, mjOBJ_JOINT, id) == j.name);
    CHECK(m->jnt_type[id] == mjJNT_HINGE);
    CHECK(m->jnt_qposadr[id] == 7 + k);
    CHECK(m->jnt_dofadr[id] == 6 + k);
    CHECK(m->jnt_limited[id] == 1);
    CHECK(degrees(m->jnt_range[2 * id]) == Approx(j.lo));
    CHECK(degrees(m->jnt_range[2 * id + 1]) == Approx(j.hi));
    CHECK(m->dof_damping[6 + k] == j.damping);
    CHECK(m->jnt_stiffness[id] == j.stiffness);
    CHECK(m->dof_armature[6 + k] == 0.01);
    CHECK(m->jnt_solimp[mjNIMP * id] == 0.0);
    CHECK(m->jnt_solimp[mjNIMP * id + 1] == 0.99);
    CHECK(m->jnt_solimp[mjNIMP * id + 2] == 0.01);
    const double n = std::sqrt(j.axis[0] * j.axis[0] + j.axis[1] * j.axis[1] + j.axis[2] * j.axis[2]);
    for (int a = 0; a < 3; ++a) CHECK(m->jnt_axis[3 * id + a] == Approx(j.axis[a] / n).margin(1e-12));
  }
  // 21 motors, not in the joint order (abdomen y before z), with their gears.
  const std::pair<const char*, double> motors[] = {
      {"abdomen_y", 40},      {"abdomen_z", 40},       {"abdomen_x", 40},     {"right_hip_x", 40},
      {"right_hip_z", 40},    {"right_hip_y", 120},    {"right_knee", 80},    {"right_ankle_x", 20},
      {"right_ankle_y", 20},  {"left_hip_x", 40},      {"left_hip_z", 40},    {"left_hip_y", 120},
      {"left_knee", 80},      {"left_ankle_x", 20},    {"left_ankle_y", 20},  {"right_shoulder1", 20},
      {"right_shoulder2", 20}, {"right_elbow", 40},    {"left_shoulder1", 20}, {"left_shoulder2", 20},
      {"left_elbow", 40}};
  REQUIRE(m->nu == 21);
  for (int i = 0; i < 21; ++i) {
    INFO(motors[i].first);
    CHECK(m->actuator_trntype[i] == mjTRN_JOINT);
    CHECK(name_of(m, mjOBJ_JOINT, m->actuator_trnid[2 * i]) == motors[i].first);
    CHECK(m->actuator_gear[6 * i] == motors[i].second);
    CHECK(m->actuator_biastype[i] == mjBIAS_NONE);
    CHECK(m->actuator_dyntype[i] == mjDYN_NONE);
  }
}

TEST_CASE("humanoid resets: any hinge angle, a quaternion of non-negative entries at 1.5 m, no contact") {
  auto task = dmc::make_task("humanoid-stand");
  dmc::Physics& p = task->physics();
  const mjModel* m = p.model();
  std::vector<double> lo(21, 1e9), hi(21, -1e9);
  for (std::uint64_t seed = 1; seed <= 200; ++seed) {
    bmpc::Rng rng(seed);
    p.reset();
    task->initialize_episode(rng);
    p.forward();
    const mjData* d = p.data();
    REQUIRE(d->ncon == 0);
    CHECK(d->qpos[0] == 0.0);
    CHECK(d->qpos[1] == 0.0);
    CHECK(d->qpos[2] == 1.5);
    double norm = 0;
    for (int i = 3; i < 7; ++i) {
      CHECK(d->qpos[i] >= 0.0);
      norm += d->qpos[i] * d->qpos[i];
    }
    CHECK(norm == Approx(1.0).epsilon(1e-12));
    for (int k = 0; k < 21; ++k) {
      const double q = d->qpos[7 + k];
      CHECK(q >= m->jnt_range[2 * (k + 1)]);
      CHECK(q <= m->jnt_range[2 * (k + 1) + 1]);
      lo[k] = std::min(lo[k], q);
      hi[k] = std::max(hi[k], q);
    }
    for (int i = 0; i < m->nv; ++i) CHECK(d->qvel[i] == 0.0);
  }
  // The draws cover most of every range.
  for (int k = 0; k < 21; ++k) {
    INFO(name_of(m, mjOBJ_JOINT, k + 1));
    const double width = m->jnt_range[2 * (k + 1) + 1] - m->jnt_range[2 * (k + 1)];
    CHECK(hi[k] - lo[k] > 0.7 * width);
  }
}

TEST_CASE("humanoid observations: joint angles, head height, extremities in torso axes, torso vertical, velocities") {
  auto task = dmc::make_task("humanoid-stand");
  dmc::Physics& p = task->physics();
  p.reset();
  // At qpos 0 the torso axes are the world's: the extremities are the bodies' positions
  // minus the torso's (hands forward of the chest, feet under the hips).
  auto obs = observe(*task);
  REQUIRE(obs.size() == 67);
  for (int i = 0; i < 21; ++i) CHECK(obs[i] == 0.0);
  CHECK(obs[21] == Approx(1.69));
  const double foot_z = -0.26 - 0.165 - 0.04 - 0.403 - 0.39;
  const double extremities[12] = {0.36, 0.17, 0.06, obs[25], 0.09, foot_z, 0.36, -0.17, 0.06, obs[31], -0.09, foot_z};
  for (int i = 0; i < 12; ++i) CHECK(obs[22 + i] == Approx(extremities[i]).margin(1e-3));
  CHECK(std::abs(obs[25]) < 0.02);  // the foot origin, under the slightly tilted waist
  CHECK(obs[34] == Approx(0.0).margin(1e-12));
  CHECK(obs[35] == Approx(0.0).margin(1e-12));
  CHECK(obs[36] == 1.0);
  // Turned a quarter about z (yaw) and raised: in torso axes nothing changes, the
  // torso's vertical stays (0, 0, 1). Joint angles and velocities land where they belong.
  mjData* d = p.data();
  d->qpos[2] = 2.0;
  d->qpos[3] = std::cos(std::numbers::pi / 4);
  d->qpos[6] = std::sin(std::numbers::pi / 4);
  d->qpos[7 + 6] = -0.5;  // right_knee
  for (int i = 0; i < 27; ++i) d->qvel[i] = 0.01 * (i + 1);
  p.forward();
  const auto turned = observe(*task);
  CHECK(turned[6] == -0.5);
  CHECK(turned[21] == Approx(2.19));
  for (int i : {0, 1, 2, 6, 7, 8}) CHECK(turned[22 + i] == Approx(obs[22 + i]).margin(1e-9));  // hands
  CHECK(turned[36] == Approx(1.0));
  for (int i = 0; i < 27; ++i) CHECK(turned[40 + i] == 0.01 * (i + 1));
  // The free joint's first three velocities are linear in world axes; the centre of mass
  // then moves with them, plus what the spinning adds.
  for (int i = 0; i < 27; ++i) d->qvel[i] = 0;
  d->qvel[0] = 0.7;
  d->qvel[1] = -0.3;
  p.forward();
  const auto moving = observe(*task);
  CHECK(moving[37] == Approx(0.7));
  CHECK(moving[38] == Approx(-0.3));
  CHECK(moving[39] == Approx(0.0).margin(1e-12));
  // Tipped a quarter about x: the torso's y-axis points up, so the world's z in torso
  // axes is (0, 1, 0).
  p.reset();
  d->qpos[3] = std::cos(std::numbers::pi / 4);
  d->qpos[4] = std::sin(std::numbers::pi / 4);
  p.forward();
  const auto tipped = observe(*task);
  CHECK(tipped[34] == Approx(0.0).margin(1e-12));
  CHECK(tipped[35] == Approx(1.0));
  CHECK(tipped[36] == Approx(0.0).margin(1e-12));
}

TEST_CASE("humanoid rewards at known states: standing, upright, small control, still or moving") {
  auto stand = dmc::make_task("humanoid-stand");
  auto walk = dmc::make_task("humanoid-walk");
  auto run = dmc::make_task("humanoid-run");
  // Sets the same state in all three.
  auto set = [&](double head_drop, double tilt, double u, double vx, double vy) {
    for (dmc::Task* t : {stand.get(), walk.get(), run.get()}) {
      dmc::Physics& p = t->physics();
      p.reset();
      mjData* d = p.data();
      d->qpos[2] -= head_drop;
      d->qpos[3] = std::cos(tilt / 2);  // tilted about y by `tilt`
      d->qpos[5] = std::sin(tilt / 2);
      for (int i = 0; i < p.model()->nu; ++i) d->ctrl[i] = u;
      d->qvel[0] = vx;
      d->qvel[1] = vy;
      p.forward();
    }
  };
  // Upright, head at 1.69 m, still, no control: stand earns 1; walk and run 1/6.
  set(0, 0, 0, 0, 0);
  CHECK(stand->reward() == Approx(1.0));
  CHECK(walk->reward() == Approx(1.0 / 6));
  CHECK(run->reward() == Approx(1.0 / 6));
  // Full control on every motor: small_control (4 + 0) / 5.
  set(0, 0, 1, 0, 0);
  CHECK(stand->reward() == Approx(0.8));
  // Moving at (0.6, 0.8), speed 1: walk earns 1, run (5 * 0.1 + 1) / 6; stand pays
  // the mean of 0.1^((v / 2)^2) over the two components.
  set(0, 0, 0, 0.6, 0.8);
  CHECK(walk->reward() == Approx(1.0));
  CHECK(run->reward() == Approx(1.5 / 6));
  CHECK(stand->reward() == Approx((std::pow(0.1, 0.09) + std::pow(0.1, 0.16)) / 2));
  // Head 0.29 + 0.35 m lower (1.05 m): standing 0.1; half-way down (0.35 / 2 below 1.4):
  // 0.1^(1/4).
  set(0.64, 0, 0, 0, 0);
  CHECK(stand->reward() == Approx(0.1));
  set(0.29 + 0.175, 0, 0, 0, 0);
  CHECK(stand->reward() == Approx(std::pow(0.1, 0.25)));
  // Lying flat (the torso's z-axis horizontal) with the head still at 1.69 m: upright
  // (0 + 1) / 1.9, the rest 1.
  dmc::Physics& p = stand->physics();
  p.reset();
  mjData* d = p.data();
  d->qpos[3] = std::cos(std::numbers::pi / 4);
  d->qpos[5] = std::sin(std::numbers::pi / 4);
  d->qpos[2] = 1.69;  // the head, 0.19 m off the torso along its z-axis, now level with it
  p.forward();
  CHECK(d->xpos[3 * p.body("head") + 2] == Approx(1.69));
  CHECK(stand->reward() == Approx(1.0 / 1.9));
}

TEST_CASE("humanoid under random actions: contacts and constraint rows within the solver's buffers") {
  // Facts sheet §5: the original peaked at 11 contacts and 40 constraint rows over
  // 3 x 1000 control steps of random actions, against MuJoCo 2.2.2's fixed buffers of
  // nconmax 100 contacts and njmax 500 rows. Floor contacts mix to condim 3, friction 1,
  // solref (0.0175, 1), solimp (0.9, 0.97, 0.002); contacts between parts are
  // frictionless (condim 1).
  dmc::ControlEnv<67, 21> env("humanoid-stand");
  const mjModel* m = env.task().physics().model();
  CHECK(m->nconmax == 100);
  CHECK(m->njmax == 500);
  const int floor = env.task().physics().geom("floor");
  bmpc::Rng rng(5);
  int max_contacts = 0, max_rows = 0, floor_contacts = 0, part_contacts = 0;
  bool floor_mix = true, part_mix = true;
  for (std::uint64_t episode = 1; episode <= 3; ++episode) {
    env.reset(episode);
    double ret = 0;
    for (int t = 0; t < dmc::kControlStepsPerEpisode; ++t) {
      bmpc::ActionVector<21> a;
      for (int i = 0; i < 21; ++i) a[i] = static_cast<float>(2.0 * rng.uniform() - 1.0);
      ret += env.step(a).reward;
      const mjData* d = env.task().physics().data();
      max_contacts = std::max(max_contacts, d->ncon);
      max_rows = std::max(max_rows, d->nefc);
      for (int c = 0; c < d->ncon; ++c) {
        const mjContact& con = d->contact[c];
        if (con.geom1 == floor || con.geom2 == floor) {
          ++floor_contacts;
          floor_mix = floor_mix && con.dim == 3 && con.friction[0] == 1.0 && std::abs(con.solref[0] - 0.0175) < 1e-12 &&
                      std::abs(con.solimp[1] - 0.97) < 1e-12 && std::abs(con.solimp[2] - 0.002) < 1e-12;
        } else {
          ++part_contacts;
          part_mix = part_mix && con.dim == 1;
        }
      }
    }
    INFO("episode " << episode << " return " << ret);
    CHECK(ret >= 0.0);
    CHECK(ret <= 1000.0);
    CHECK(ret < 100.0);  // random actions: it falls and lies there
  }
  INFO("at most " << max_contacts << " contacts and " << max_rows << " constraint rows; " << floor_contacts
                  << " floor and " << part_contacts << " part-to-part contacts seen");
  CHECK(floor_contacts > 0);
  CHECK(floor_mix);
  CHECK(part_mix);
  CHECK(max_contacts >= 4);  // lying on the floor
  // Of the order of the original's (11 and 40), far inside the buffers.
  CHECK(max_contacts <= 25);
  CHECK(max_rows <= 100);
  CHECK(max_contacts < m->nconmax);
  CHECK(max_rows < m->njmax);
  for (int w = 0; w < mjNWARNING; ++w) CHECK(env.task().physics().data()->warning[w].number == 0);
}
