// bmpc-eval: loads a bmpc-train checkpoint (or its exported policy.bin) and reports the
// returns of the MPC policy and/or the network policy over N episodes: each episode's,
// their mean, standard deviation and 95 % confidence interval, optionally as CSV or
// JSON. The task, the preset, the sizes and the planner's settings come from the file.

#include <cstdio>
#include <exception>
#include <string>

#include <bmpc/agent/trainer.hpp>
#include <bmpc/io/checkpoint.hpp>

#include "dmc/task.hpp"
#include "programs/cli.hpp"

int main(int argc, char** argv) {
  programs::EvalOptions o;
  CLI::App app{"Evaluates a bmpc-train checkpoint with the MPC policy and the network policy."};
  programs::add_eval_options(app, o);
  if (const int code = programs::parse_command_line(app, argc, argv); code >= 0) return code;

  try {
    const bmpc::io::CheckpointReader file(o.checkpoint);
    const bmpc::Dims dims = file.header().sizes();
    if (file.has("config.trainer")) {
      const bmpc::TrainerConfig recorded = bmpc::read_trainer_config(file);
      if (o.task.empty()) o.task = recorded.task;
      if (o.preset.empty()) o.preset = recorded.preset;
    }
    if (file.has("trainer.step")) file.read_values("trainer.step", &o.step, 1);
    if (o.task.empty()) {
      std::fprintf(stderr, "error: %s records no task; give --task\n", o.checkpoint.c_str());
      return programs::kExitUsage;
    }
    const dmc::TaskInfo task = dmc::task_info(o.task);  // throws for an unknown task
    if (task.obs_dim != dims.obs || task.action_dim != dims.action) {
      std::fprintf(stderr, "error: %s holds an agent of obs %d, action %d; %s has obs %d, action %d\n",
                   o.checkpoint.c_str(), dims.obs, dims.action, o.task.c_str(), task.obs_dim, task.action_dim);
      return programs::kExitError;
    }
    const auto& instance = programs::find_instance(dims, o.preset);
    o.preset = instance.preset;
    return instance.evaluate(o);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "error: %s\n", e.what());
    return programs::kExitError;
  }
}
