#pragma once
// The command lines of bmpc-train and bmpc-eval; shared by the programs and the
// command-line fuzzer.

#include <CLI/CLI.hpp>

#include <string>

#include "programs/options.hpp"

namespace programs {

// bmpc-train's options. A later value wins, so that scripts can pass defaults and their
// callers override them.
inline void add_train_options(CLI::App& app, TrainOptions& o, bool& list) {
  app.option_defaults()->multi_option_policy(CLI::MultiOptionPolicy::TakeLast);
  app.add_option("--task", o.task, "task name, e.g. cartpole-swingup (see --list)")->capture_default_str();
  app.add_option("--steps", o.steps, "agent steps (each is 2 control steps)")->capture_default_str()->check(CLI::PositiveNumber);
  app.add_option("--seed", o.seed, "seed of the agent and the environment")->capture_default_str()->check(CLI::NonNegativeNumber);
  app.add_option("--preset", o.preset, "model size: cpu, small, 1m or 5m")->capture_default_str();
  app.add_option("--recipe", o.recipe, "learning recipe: bmpc, tdmpc2, variant1, variant2, variant3, variant3_released")
      ->capture_default_str();
  app.add_flag("--episodic", o.episodic, "learn terminations (tasks that terminate turn it on by themselves)");
  app.add_option("--threads", o.threads, "planner threads")->capture_default_str()->check(CLI::Range(1, 256));
  app.add_option("--eval-every", o.eval_every, "steps between evaluations")->capture_default_str()->check(CLI::PositiveNumber);
  app.add_option("--eval-episodes", o.eval_episodes, "episodes per evaluation")->capture_default_str()->check(CLI::NonNegativeNumber);
  app.add_option("--checkpoint-every", o.checkpoint_every, "steps between checkpoints (0: at the end only)")
      ->capture_default_str()->check(CLI::NonNegativeNumber);
  app.add_option("--seed-steps", o.seed_steps, "random-action steps before the first update (-1: max(1000, 5 x episode length) = 2500)")
      ->capture_default_str()->check(CLI::Range(-1L, 1L << 40));
  app.add_option("--stop-at", o.stop_at, "stop (with a checkpoint) at the first episode end at or after this step")
      ->check(CLI::NonNegativeNumber);
  app.add_flag("--no-timing", o.no_timing,
               "leave plan_ms, steps_per_s and wall_s empty in metrics.csv: the same seed and threads then "
               "write the same file");
  app.add_option("--out", o.out, "output folder (default out/<task>-<preset>-s<seed>)");
  app.add_option("--resume", o.resume, "continue from this checkpoint")->check(CLI::ExistingFile);
  app.add_flag("--list", list, "list the tasks and compiled presets, then exit");
}

// bmpc-eval's options.
inline void add_eval_options(CLI::App& app, EvalOptions& o) {
  app.option_defaults()->multi_option_policy(CLI::MultiOptionPolicy::TakeLast);
  app.add_option("checkpoint", o.checkpoint, "checkpoint.bin or policy.bin of a bmpc-train run")
      ->required()->check(CLI::ExistingFile);
  app.add_option("--task", o.task, "task (default: the one the checkpoint records)");
  app.add_option("--preset", o.preset, "model preset (default: the compiled one of the file's sizes)");
  app.add_option("--episodes", o.episodes, "episodes per policy")->capture_default_str()->check(CLI::PositiveNumber);
  app.add_option("--threads", o.threads, "planner threads")->capture_default_str()->check(CLI::Range(1, 256));
}

}  // namespace programs
