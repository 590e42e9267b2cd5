#pragma once
// A DeepMind Control task re-created in MuJoCo: its model, reset distribution,
// observation and reward, behind one small interface, so that one environment template
// serves every task of the same sizes.

#include <bmpc/math/random.hpp>

#include <memory>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "dmc/physics.hpp"

namespace dmc {

// Every task runs 1000 control steps per episode (dm_control's time limits).
inline constexpr int kControlStepsPerEpisode = 1000;

struct TaskInfo {
  std::string name;        // e.g. "cartpole-swingup"
  std::string model_file;  // file name in the model directory
  int obs_dim = 0;
  int action_dim = 0;
  int sub_steps = 1;       // physics steps per control step
  bool terminates = false; // episodes can end in a terminal state (train with ModelConfig::episodic)
};

class Task {
 public:
  // Loads the task's model from the model directory (find_model).
  explicit Task(TaskInfo info);
  virtual ~Task() = default;
  Task(const Task&) = delete;
  Task& operator=(const Task&) = delete;

  const TaskInfo& info() const noexcept { return info_; }
  Physics& physics() noexcept { return physics_; }
  const Physics& physics() const noexcept { return physics_; }

  // Draws the episode's initial state; runs after Physics::reset, and the environment
  // calls Physics::forward afterwards.
  virtual void initialize_episode(bmpc::Rng& rng) = 0;
  // Writes info().obs_dim values in the documented order.
  virtual void observe(std::span<double> out) const = 0;
  // The reward of the state reached, in [0, 1]; reads the raw controls from data->ctrl.
  virtual double reward() const = 0;
  // Whether the state reached is terminal (only tasks with info().terminates say so).
  virtual bool terminated() const { return false; }

 protected:
  // qpos[joint] ~ U(range) for each listed limited joint.
  void randomize_limited_joints(bmpc::Rng& rng, std::initializer_list<const char*> joints);
  // Redraws with `draw` until MuJoCo finds no contact (at most 1000 tries).
  template <typename Draw>
  void draw_without_contacts(Draw&& draw) {
    for (int attempt = 0; attempt < 1000; ++attempt) {
      draw();
      physics_.forward();
      if (physics_.data()->ncon == 0) return;
    }
    throw ModelError(info_.name + ": no contact-free initial state in 1000 draws");
  }

 private:
  TaskInfo info_;
  Physics physics_;
};

// Uniform in [lo, hi).
inline double uniform(bmpc::Rng& rng, double lo, double hi) { return lo + (hi - lo) * rng.uniform(); }

// The tasks, by their TD-MPC2 names ("cartpole-swingup", "cup-catch", ...).
const std::vector<std::string>& task_names();
// Builds a task; throws std::invalid_argument listing the known names for an unknown one.
std::unique_ptr<Task> make_task(std::string_view name);
// Sizes of a task without loading its model.
TaskInfo task_info(std::string_view name);

}  // namespace dmc
