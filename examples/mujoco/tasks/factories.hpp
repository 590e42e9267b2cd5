#pragma once
// One factory per task; the registry (registry.cpp) lists them with their sizes.

#include <memory>

#include "dmc/task.hpp"

namespace dmc::tasks {

std::unique_ptr<Task> pendulum_swingup(TaskInfo info);
std::unique_ptr<Task> cartpole_balance(TaskInfo info);
std::unique_ptr<Task> cartpole_swingup(TaskInfo info);
std::unique_ptr<Task> cartpole_balance_episodic(TaskInfo info);
std::unique_ptr<Task> acrobot_swingup(TaskInfo info);
std::unique_ptr<Task> reacher_easy(TaskInfo info);
std::unique_ptr<Task> reacher_hard(TaskInfo info);
std::unique_ptr<Task> finger_spin(TaskInfo info);
std::unique_ptr<Task> cup_catch(TaskInfo info);
std::unique_ptr<Task> cheetah_run(TaskInfo info);
std::unique_ptr<Task> walker_stand(TaskInfo info);
std::unique_ptr<Task> walker_walk(TaskInfo info);
std::unique_ptr<Task> walker_run(TaskInfo info);
std::unique_ptr<Task> hopper_stand(TaskInfo info);
std::unique_ptr<Task> hopper_hop(TaskInfo info);
std::unique_ptr<Task> humanoid_stand(TaskInfo info);
std::unique_ptr<Task> humanoid_walk(TaskInfo info);
std::unique_ptr<Task> humanoid_run(TaskInfo info);

}  // namespace dmc::tasks
