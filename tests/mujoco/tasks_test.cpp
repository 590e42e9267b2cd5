// Every task: sizes, the physical quantities of the facts sheet, rewards in [0, 1],
// seeded resets, episode length; hand-written controllers where one is easy; the
// adapter's conventions and errors.

#include <catch2/catch.hpp>

#include <cstdlib>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <numbers>
#include <stdexcept>
#include <string>
#include <vector>

#include "dmc/control_env.hpp"

namespace {

struct Facts {
  const char* task;
  int obs, action, positions, dofs, sub_steps;
  double timestep;
  mjtIntegrator integrator;
  double total_mass;
};

constexpr mjtIntegrator kEuler = mjINT_EULER, kRk4 = mjINT_RK4;

// Facts sheet §4 and §6; masses as MuJoCo 2.2.2 compiles the original models.
const Facts kFacts[] = {
    {"pendulum-swingup", 3, 1, 1, 1, 1, 0.02, kEuler, 1.0},
    {"cartpole-balance", 5, 1, 2, 2, 1, 0.01, kRk4, 1.1},
    {"cartpole-swingup", 5, 1, 2, 2, 1, 0.01, kRk4, 1.1},
    {"cartpole-balance-episodic", 5, 1, 2, 2, 1, 0.01, kRk4, 1.1},
    {"acrobot-swingup", 6, 1, 2, 2, 1, 0.01, kRk4, 2.0},
    {"reacher-easy", 6, 2, 2, 2, 1, 0.02, kEuler, 0.041888 + 0.035605 + 0.0041888},
    {"reacher-hard", 6, 2, 2, 2, 1, 0.02, kEuler, 0.041888 + 0.035605 + 0.0041888},
    {"finger-spin", 9, 2, 3, 3, 2, 0.01, kEuler, 0.83345 + 0.68678 + 2.45882},
    {"cup-catch", 8, 2, 4, 4, 10, 0.002, kEuler, 0.065153 + 0.06545},
    {"cheetah-run", 17, 6, 9, 9, 1, 0.01, kEuler, 14.0},
    {"walker-stand", 24, 6, 9, 9, 10, 0.0025, kEuler, 28.5403},
    {"walker-walk", 24, 6, 9, 9, 10, 0.0025, kEuler, 28.5403},
    {"walker-run", 24, 6, 9, 9, 10, 0.0025, kEuler, 28.5403},
    {"hopper-stand", 15, 4, 7, 7, 4, 0.005, kEuler, 12.4392},
    {"hopper-hop", 15, 4, 7, 7, 4, 0.005, kEuler, 12.4392},
    // A free joint: 7 positions (position, quaternion) and 6 velocities.
    {"humanoid-stand", 67, 21, 28, 27, 5, 0.005, kEuler, 40.844},
    {"humanoid-walk", 67, 21, 28, 27, 5, 0.005, kEuler, 40.844},
    {"humanoid-run", 67, 21, 28, 27, 5, 0.005, kEuler, 40.844},
};

// One control step through the Task interface (the sizes are run-time here).
void control_step(dmc::Task& task, const std::vector<double>& action) {
  for (std::size_t i = 0; i < action.size(); ++i) task.physics().data()->ctrl[i] = action[i];
  task.physics().step(task.info().sub_steps);
}

std::vector<double> start(dmc::Task& task, std::uint64_t seed) {
  bmpc::Rng rng(seed);
  task.physics().reset();
  task.initialize_episode(rng);
  task.physics().forward();
  std::vector<double> obs(static_cast<std::size_t>(task.info().obs_dim));
  task.observe(obs);
  return obs;
}

}  // namespace

TEST_CASE("the task table lists every task with the facts sheet's sizes") {
  REQUIRE(dmc::task_names().size() == std::size(kFacts));
  for (const Facts& f : kFacts) {
    const dmc::TaskInfo info = dmc::task_info(f.task);
    CHECK(info.obs_dim == f.obs);
    CHECK(info.action_dim == f.action);
    CHECK(info.sub_steps == f.sub_steps);
  }
}

TEST_CASE("every task compiles with the facts sheet's mass, degrees of freedom, timestep and integrator") {
  for (const Facts& f : kFacts) {
    INFO(f.task);
    auto task = dmc::make_task(f.task);
    const mjModel* m = task->physics().model();
    CHECK(m->nq == f.positions);
    CHECK(m->nv == f.dofs);
    CHECK(m->nu == f.action);
    CHECK(m->opt.timestep == Approx(f.timestep).epsilon(1e-12));
    CHECK(m->opt.integrator == f.integrator);
    CHECK(task->physics().total_mass() == Approx(f.total_mass).epsilon(1e-5));
    for (int i = 0; i < m->nu; ++i) {
      CHECK(m->actuator_ctrllimited[i] == 1);
      CHECK(m->actuator_ctrlrange[2 * i] == -1.0);
      CHECK(m->actuator_ctrlrange[2 * i + 1] == 1.0);
    }
  }
}

TEST_CASE("under random actions every task gives finite observations and rewards in [0, 1]") {
  for (const Facts& f : kFacts) {
    INFO(f.task);
    auto task = dmc::make_task(f.task);
    bmpc::Rng rng(7);
    start(*task, 11);
    std::vector<double> action(static_cast<std::size_t>(f.action)), obs(static_cast<std::size_t>(f.obs));
    double lo = 1, hi = 0;
    bool finite = true;
    for (int t = 0; t < dmc::kControlStepsPerEpisode; ++t) {
      for (double& a : action) a = 2.0 * rng.uniform() - 1.0;
      control_step(*task, action);
      task->observe(obs);
      for (double o : obs) finite = finite && std::isfinite(o);
      const double r = task->reward();
      lo = std::min(lo, r);
      hi = std::max(hi, r);
    }
    CHECK(finite);
    CHECK(lo >= 0.0);
    CHECK(hi <= 1.0);
    for (int w = 0; w < mjNWARNING; ++w) CHECK(task->physics().data()->warning[w].number == 0);
  }
}

TEST_CASE("seeded resets are reproducible and differ between seeds", "[memory]") {
  for (const Facts& f : kFacts) {
    INFO(f.task);
    auto task = dmc::make_task(f.task);
    const auto a = start(*task, 3), b = start(*task, 3), c = start(*task, 4);
    CHECK(a == b);
    CHECK(a != c);
  }
}

TEST_CASE("the environment adapter: 1000 control steps, action repeat 2 summing rewards, 500 agent steps") {
  dmc::ControlEnv<5, 1> control("cartpole-swingup");
  auto env = dmc::make_dmc_env<5, 1>("cartpole-swingup");
  const auto o1 = control.reset(5);
  const auto o2 = env.reset(5);
  CHECK(o1 == o2);
  const bmpc::ActionVector<1> action = bmpc::ActionVector<1>::Constant(0.3f);
  double ret = 0;
  int agent_steps = 0;
  for (;;) {
    const auto r1 = control.step(action);
    const auto r2 = control.step(action);
    const auto r = env.step(action);
    ++agent_steps;
    CHECK(r.reward == Approx(r1.reward + r2.reward).epsilon(1e-12));
    CHECK(r.observation == r2.observation);
    CHECK(r.truncated == r2.truncated);
    CHECK_FALSE(r.terminated);
    ret += r.reward;
    if (r.truncated) break;
  }
  CHECK(agent_steps == dmc::kAgentStepsPerEpisode);
  CHECK(ret >= 0.0);
  CHECK(ret <= 1000.0);
  CHECK(control.steps() == dmc::kControlStepsPerEpisode);
  // Out-of-range actions are clamped to the control range, as MuJoCo's forces would be.
  control.reset(5);
  control.step(bmpc::ActionVector<1>::Constant(7.0f));
  CHECK(control.task().physics().data()->ctrl[0] == 1.0);
}

TEST_CASE("the adapter rejects wrong sizes, stepping before reset and non-finite actions", "[memory]") {
  CHECK_THROWS_AS((dmc::ControlEnv<4, 1>("cartpole-swingup")), bmpc::SizeError);
  CHECK_THROWS_AS((dmc::ControlEnv<5, 2>("cartpole-swingup")), bmpc::SizeError);
  dmc::ControlEnv<3, 1> env("pendulum-swingup");
  CHECK_THROWS_AS(env.step(bmpc::ActionVector<1>::Zero()), bmpc::Error);
  env.reset(1);
  CHECK_THROWS_AS(env.step(bmpc::ActionVector<1>::Constant(std::nanf(""))), bmpc::NumericError);
}

TEST_CASE("unknown tasks, missing and invalid model files are clear errors naming what was asked for", "[memory]") {
  try {
    dmc::make_task("cartpole-juggle");
    FAIL("no exception");
  } catch (const std::invalid_argument& e) {
    const std::string what = e.what();
    CHECK_THAT(what, Catch::Contains("cartpole-juggle") && Catch::Contains("cartpole-swingup") &&
                         Catch::Contains("hopper-hop"));
  }
  try {
    dmc::find_model("no_such_model.xml");
    FAIL("no exception");
  } catch (const dmc::ModelError& e) {
    CHECK_THAT(std::string(e.what()), Catch::Contains("no_such_model.xml") && Catch::Contains("BMPC_MUJOCO_MODELS"));
  }
  const auto dir = std::filesystem::temp_directory_path() / "bmpc_dmc_invalid_model";
  std::filesystem::create_directories(dir);
  const auto bad = dir / "broken.xml";
  std::ofstream(bad) << "<mujoco><worldbody><body><joint type=\"hinge\" range=\"0 1\"/></body></worldbody></mujoco>";
  try {
    dmc::Physics physics(bad);
    FAIL("no exception");
  } catch (const dmc::ModelError& e) {
    CHECK_THAT(std::string(e.what()), Catch::Contains(bad.string()));
  }
  CHECK_THROWS_AS(dmc::Physics(dir / "absent.xml"), dmc::ModelError);
  std::filesystem::remove_all(dir);
}

TEST_CASE("BMPC_MUJOCO_MODELS points the tasks at another model folder, whatever the working directory") {
  const auto dir = std::filesystem::temp_directory_path() / "bmpc_dmc_model_dir";
  std::filesystem::create_directories(dir);
  std::filesystem::copy_file(dmc::find_model("pendulum.xml"), dir / "pendulum.xml",
                             std::filesystem::copy_options::overwrite_existing);
  const auto cwd = std::filesystem::current_path();
  std::filesystem::current_path(std::filesystem::temp_directory_path());
  ::setenv("BMPC_MUJOCO_MODELS", dir.c_str(), 1);
  CHECK(dmc::find_model("pendulum.xml") == dir / "pendulum.xml");
  CHECK(dmc::make_task("pendulum-swingup")->physics().path() == dir / "pendulum.xml");
  // Files the folder lacks are still found in the built-in places.
  CHECK(dmc::find_model("walker.xml").parent_path() != dir);
  ::unsetenv("BMPC_MUJOCO_MODELS");
  std::filesystem::current_path(cwd);
  std::filesystem::remove_all(dir);
}

TEST_CASE("pendulum held upright earns reward 1 on every step") {
  dmc::ControlEnv<3, 1> env("pendulum-swingup");
  env.reset(1);
  auto& p = env.task().physics();
  p.data()->qpos[0] = 0.0;
  p.data()->qvel[0] = 0.0;
  p.forward();
  bmpc::ActionVector<1> u;
  double total = 0;
  for (int t = 0; t < dmc::kControlStepsPerEpisode; ++t) {
    const double theta = p.data()->qpos[0], omega = p.data()->qvel[0];
    u[0] = static_cast<float>(std::clamp(-10.0 * theta - 1.0 * omega, -1.0, 1.0));
    total += env.step(u).reward;
  }
  CHECK(total == dmc::kControlStepsPerEpisode);
}

TEST_CASE("an LQR controller keeps cartpole-balance upright with high reward") {
  // Discrete LQR gains of the cartpole linearised about upright (cart 1 kg, pole 0.1 kg
  // with its centre 0.5 m up, force 10 u, dt 0.01; Q = diag(1, 10, 0.1, 0.1), R = 1).
  dmc::ControlEnv<5, 1> env("cartpole-balance");
  for (std::uint64_t seed : {1, 2, 3}) {
    auto obs = env.reset(seed);
    double total = 0;
    for (int t = 0; t < dmc::kControlStepsPerEpisode; ++t) {
      const double x = obs[0], theta = std::atan2(obs[2], obs[1]), v = obs[3], omega = obs[4];
      bmpc::ActionVector<1> u;
      u[0] = static_cast<float>(std::clamp(0.927 * x + 7.56 * theta + 1.15 * v + 1.85 * omega, -1.0, 1.0));
      const auto r = env.step(u);
      total += r.reward;
      obs = r.observation;
    }
    INFO("seed " << seed);
    CHECK(obs[1] > 0.99);  // still upright
    CHECK(total > 900.0);
  }
}

TEST_CASE("cartpole-balance-episodic ends when the pole leaves 12 degrees, not while LQR balances it") {
  dmc::ControlEnv<5, 1> env("cartpole-balance-episodic");
  CHECK(dmc::task_info("cartpole-balance-episodic").terminates);
  CHECK_FALSE(dmc::task_info("cartpole-balance").terminates);
  // Zero action: the pole falls, and the step that takes it past 12° ends the episode.
  auto obs = env.reset(4);
  int steps = 0;
  bmpc::StepResult<5> r;
  do {
    r = env.step(bmpc::ActionVector<1>::Zero());
    CHECK(r.reward == 1.0);
    ++steps;
  } while (!r.terminated && steps < dmc::kControlStepsPerEpisode);
  CHECK(r.terminated);
  CHECK_FALSE(r.truncated);
  CHECK(std::abs(std::atan2(r.observation[2], r.observation[1])) > 12.0 * std::numbers::pi / 180.0);
  CHECK(steps < 300);
  CHECK_THROWS_AS(env.step(bmpc::ActionVector<1>::Zero()), bmpc::Error);  // a new episode needs reset()
  // The LQR controller of cartpole-balance keeps it going for the whole 1000 steps.
  obs = env.reset(5);
  for (int t = 0; t < dmc::kControlStepsPerEpisode; ++t) {
    const double x = obs[0], theta = std::atan2(obs[2], obs[1]), v = obs[3], omega = obs[4];
    bmpc::ActionVector<1> u;
    u[0] = static_cast<float>(std::clamp(0.927 * x + 7.56 * theta + 1.15 * v + 1.85 * omega, -1.0, 1.0));
    r = env.step(u);
    REQUIRE_FALSE(r.terminated);
    obs = r.observation;
  }
  CHECK(r.truncated);
}

TEST_CASE("walker-stand under zero action falls and earns little") {
  dmc::ControlEnv<24, 6> env("walker-stand");
  double total = 0;
  bmpc::StepResult<24> last;
  env.reset(1);
  for (int t = 0; t < dmc::kControlStepsPerEpisode; ++t) {
    last = env.step(bmpc::ActionVector<6>::Zero());
    total += last.reward;
  }
  CHECK(last.observation[14] < 0.6);  // torso height: lying on the floor
  CHECK(total < 300.0);
}
