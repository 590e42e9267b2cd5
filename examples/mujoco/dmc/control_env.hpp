#pragma once
// The environment adapter: a Task behind the bmpc environment concept, one dm_control
// control step per step() (DmcEnv adds TD-MPC2's action repeat of 2).

#include <bmpc/core/error.hpp>
#include <bmpc/env/environment.hpp>
#include <bmpc/env/wrappers.hpp>

#include <algorithm>
#include <array>
#include <memory>
#include <string>
#include <string_view>
#include <utility>

#include "dmc/task.hpp"

namespace dmc {

template <int Obs, int Act>
class ControlEnv {
 public:
  static constexpr int obs_dim = Obs;
  static constexpr int action_dim = Act;

  // Takes a task whose sizes are Obs and Act; throws bmpc::SizeError otherwise.
  explicit ControlEnv(std::unique_ptr<Task> task) : task_(std::move(task)) {
    if (!task_) throw bmpc::Error("dmc::ControlEnv: no task");
    const TaskInfo& info = task_->info();
    bmpc::check_size(("dmc::ControlEnv<" + info.name + "> observation").c_str(), Obs, info.obs_dim);
    bmpc::check_size(("dmc::ControlEnv<" + info.name + "> action").c_str(), Act, info.action_dim);
    bmpc::check_size(("dmc::ControlEnv<" + info.name + "> actuators").c_str(), Act, task_->physics().model()->nu);
  }
  explicit ControlEnv(std::string_view task_name) : ControlEnv(make_task(task_name)) {}

  bmpc::Observation<Obs> reset(std::uint64_t seed) {
    bmpc::Rng rng(seed);
    Physics& p = task_->physics();
    p.reset();
    task_->initialize_episode(rng);
    p.forward();
    steps_ = 0;
    started_ = true;
    return observation();
  }

  // Maps each action entry from [-1, 1] (clamped) to its actuator's control range.
  bmpc::StepResult<Obs> step(const bmpc::ActionVector<Act>& action) {
    if (!started_) throw bmpc::Error("dmc::ControlEnv<" + task_->info().name + ">: step() before reset()");
    if (!action.allFinite()) throw bmpc::NumericError("dmc::ControlEnv<" + task_->info().name + ">: non-finite action");
    Physics& p = task_->physics();
    const mjModel* m = p.model();
    for (int i = 0; i < Act; ++i) {
      const double a = std::clamp(static_cast<double>(action[i]), -1.0, 1.0);
      const double lo = m->actuator_ctrlrange[2 * i], hi = m->actuator_ctrlrange[2 * i + 1];
      p.data()->ctrl[i] = m->actuator_ctrllimited[i] ? lo + (a + 1.0) * 0.5 * (hi - lo) : a;
    }
    p.step(task_->info().sub_steps);
    ++steps_;
    bmpc::StepResult<Obs> out;
    out.observation = observation();
    out.reward = task_->reward();
    out.terminated = task_->terminated();
    out.truncated = !out.terminated && steps_ >= kControlStepsPerEpisode;
    if (out.terminated || out.truncated) started_ = false;
    return out;
  }

  Task& task() noexcept { return *task_; }
  const Task& task() const noexcept { return *task_; }
  int steps() const noexcept { return steps_; }

 private:
  bmpc::Observation<Obs> observation() const {
    std::array<double, Obs> raw{};
    task_->observe(raw);
    bmpc::Observation<Obs> out;
    for (int i = 0; i < Obs; ++i) out[i] = static_cast<float>(raw[i]);
    return out;
  }

  std::unique_ptr<Task> task_;
  int steps_ = 0;
  bool started_ = false;
};

// TD-MPC2's DMControl environment: every action applied for 2 control steps, rewards
// summed, 500 agent steps per episode, returns in [0, 1000].
template <int Obs, int Act>
using DmcEnv = bmpc::ActionRepeat<ControlEnv<Obs, Act>>;

inline constexpr int kActionRepeat = 2;
inline constexpr int kAgentStepsPerEpisode = kControlStepsPerEpisode / kActionRepeat;

template <int Obs, int Act>
DmcEnv<Obs, Act> make_dmc_env(std::string_view task_name) {
  return DmcEnv<Obs, Act>(ControlEnv<Obs, Act>(task_name), kActionRepeat);
}

}  // namespace dmc
