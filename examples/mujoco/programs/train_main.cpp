// bmpc-train: trains BMPC on a MuJoCo re-creation of a DeepMind Control task, with
// progress on the terminal, metrics.csv and periodic checkpoints in the output folder.

#include <CLI/CLI.hpp>

#include <cstdio>
#include <exception>

#include "dmc/task.hpp"
#include "programs/options.hpp"

int main(int argc, char** argv) {
  programs::TrainOptions o;
  bool list = false;
  CLI::App app{"Trains a BMPC agent on a MuJoCo DeepMind Control task (500 agent steps per episode)."};
  // A later value wins, so that scripts can pass defaults and their callers override them.
  app.option_defaults()->multi_option_policy(CLI::MultiOptionPolicy::TakeLast);
  app.add_option("--task", o.task, "task name, e.g. cartpole-swingup (see --list)")->capture_default_str();
  app.add_option("--steps", o.steps, "agent steps (each is 2 control steps)")->capture_default_str()->check(CLI::PositiveNumber);
  app.add_option("--seed", o.seed, "seed of the agent and the environment")->capture_default_str()->check(CLI::NonNegativeNumber);
  app.add_option("--preset", o.preset, "model size: cpu, small, 1m or 5m")->capture_default_str();
  app.add_option("--threads", o.threads, "planner threads")->capture_default_str()->check(CLI::Range(1, 256));
  app.add_option("--eval-every", o.eval_every, "steps between evaluations")->capture_default_str()->check(CLI::PositiveNumber);
  app.add_option("--eval-episodes", o.eval_episodes, "episodes per evaluation")->capture_default_str()->check(CLI::NonNegativeNumber);
  app.add_option("--checkpoint-every", o.checkpoint_every, "steps between checkpoints (0: at the end only)")
      ->capture_default_str()->check(CLI::NonNegativeNumber);
  app.add_option("--seed-steps", o.seed_steps, "random-action steps before the first update (-1: the spec's 2500)")
      ->capture_default_str()->check(CLI::Range(-1L, 1L << 40));
  app.add_option("--stop-at", o.stop_at, "stop (with a checkpoint) at the first episode end at or after this step")
      ->check(CLI::NonNegativeNumber);
  app.add_option("--out", o.out, "output folder (default out/<task>-<preset>-s<seed>)");
  app.add_option("--resume", o.resume, "continue from this checkpoint")->check(CLI::ExistingFile);
  app.add_flag("--list", list, "list the tasks and compiled presets, then exit");
  CLI11_PARSE(app, argc, argv);

  try {
    if (list) {
      for (const auto& name : dmc::task_names()) {
        const auto info = dmc::task_info(name);
        std::printf("%-18s obs %2d  action %d  presets:", name.c_str(), info.obs_dim, info.action_dim);
        for (const auto& i : programs::instances()) {
          if (i.obs_dim == info.obs_dim && i.action_dim == info.action_dim) std::printf(" %s", i.preset);
        }
        std::printf("\n");
      }
      return 0;
    }
    const auto& instance = programs::find_instance(o.task, o.preset);
    if (o.out.empty()) o.out = "out/" + o.task + "-" + o.preset + "-s" + std::to_string(o.seed);
    return instance.train(o);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "error: %s\n", e.what());
    return 1;
  }
}
