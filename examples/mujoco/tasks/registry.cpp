// The task table: names, model files, sizes and control sub-steps (facts sheet §6).

#include <array>
#include <stdexcept>

#include "tasks/factories.hpp"

namespace dmc {

namespace {

struct Entry {
  TaskInfo info;
  std::unique_ptr<Task> (*make)(TaskInfo);
};

const std::vector<Entry>& table() {
  static const std::vector<Entry> entries = {
      {{"pendulum-swingup", "pendulum.xml", 3, 1, 1}, tasks::pendulum_swingup},
      {{"cartpole-balance", "cartpole.xml", 5, 1, 1}, tasks::cartpole_balance},
      {{"cartpole-swingup", "cartpole.xml", 5, 1, 1}, tasks::cartpole_swingup},
      {{"cartpole-balance-episodic", "cartpole.xml", 5, 1, 1, true}, tasks::cartpole_balance_episodic},
      {{"acrobot-swingup", "acrobot.xml", 6, 1, 1}, tasks::acrobot_swingup},
      {{"reacher-easy", "reacher.xml", 6, 2, 1}, tasks::reacher_easy},
      {{"reacher-hard", "reacher.xml", 6, 2, 1}, tasks::reacher_hard},
      {{"finger-spin", "finger.xml", 9, 2, 2}, tasks::finger_spin},
      {{"cup-catch", "ball_in_cup.xml", 8, 2, 10}, tasks::cup_catch},
      {{"cheetah-run", "cheetah.xml", 17, 6, 1}, tasks::cheetah_run},
      {{"walker-stand", "walker.xml", 24, 6, 10}, tasks::walker_stand},
      {{"walker-walk", "walker.xml", 24, 6, 10}, tasks::walker_walk},
      {{"walker-run", "walker.xml", 24, 6, 10}, tasks::walker_run},
      {{"hopper-stand", "hopper.xml", 15, 4, 4}, tasks::hopper_stand},
      {{"hopper-hop", "hopper.xml", 15, 4, 4}, tasks::hopper_hop},
      {{"humanoid-stand", "humanoid.xml", 67, 21, 5}, tasks::humanoid_stand},
      {{"humanoid-walk", "humanoid.xml", 67, 21, 5}, tasks::humanoid_walk},
      {{"humanoid-run", "humanoid.xml", 67, 21, 5}, tasks::humanoid_run},
  };
  return entries;
}

const Entry& lookup(std::string_view name) {
  for (const Entry& e : table()) {
    if (e.info.name == name) return e;
  }
  std::string known;
  for (const Entry& e : table()) known += (known.empty() ? "" : ", ") + e.info.name;
  throw std::invalid_argument("unknown task '" + std::string(name) + "'; known tasks: " + known);
}

}  // namespace

const std::vector<std::string>& task_names() {
  static const std::vector<std::string> names = [] {
    std::vector<std::string> out;
    for (const Entry& e : table()) out.push_back(e.info.name);
    return out;
  }();
  return names;
}

TaskInfo task_info(std::string_view name) { return lookup(name).info; }

std::unique_ptr<Task> make_task(std::string_view name) {
  const Entry& e = lookup(name);
  return e.make(e.info);
}

Task::Task(TaskInfo info) : info_(std::move(info)), physics_(find_model(info_.model_file)) {}

void Task::randomize_limited_joints(bmpc::Rng& rng, std::initializer_list<const char*> joints) {
  mjModel* m = physics_.model();
  for (const char* name : joints) {
    const int j = physics_.joint(name);
    if (!m->jnt_limited[j]) throw ModelError(info_.name + ": joint '" + name + "' has no range to draw from");
    physics_.data()->qpos[m->jnt_qposadr[j]] = uniform(rng, m->jnt_range[2 * j], m->jnt_range[2 * j + 1]);
  }
}

}  // namespace dmc
