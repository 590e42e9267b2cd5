// bmpc-eval: loads a bmpc-train checkpoint and reports the mean ± std return of the MPC
// policy and of the network policy over N episodes.

#include <CLI/CLI.hpp>

#include <cstdio>
#include <exception>
#include <fstream>
#include <string>

#include "programs/options.hpp"

namespace {

// Task and preset from the run.txt that bmpc-train writes beside its checkpoint.
void read_run_file(programs::EvalOptions& o) {
  std::ifstream in(programs::run_file(o.checkpoint.parent_path()));
  for (std::string line; std::getline(in, line);) {
    const auto eq = line.find('=');
    if (eq == std::string::npos) continue;
    const std::string key = line.substr(0, eq), value = line.substr(eq + 1);
    if (key == "task" && o.task.empty()) o.task = value;
    if (key == "preset" && o.preset.empty()) o.preset = value;
  }
}

}  // namespace

int main(int argc, char** argv) {
  programs::EvalOptions o;
  CLI::App app{"Evaluates a bmpc-train checkpoint with the MPC policy and the network policy."};
  // A later value wins, so that scripts can pass defaults and their callers override them.
  app.option_defaults()->multi_option_policy(CLI::MultiOptionPolicy::TakeLast);
  app.add_option("checkpoint", o.checkpoint, "checkpoint file (checkpoint.bin of a bmpc-train run)")
      ->required()->check(CLI::ExistingFile);
  app.add_option("--task", o.task, "task (default: from run.txt beside the checkpoint)");
  app.add_option("--preset", o.preset, "model preset (default: from run.txt beside the checkpoint)");
  app.add_option("--episodes", o.episodes, "episodes per policy")->capture_default_str()->check(CLI::PositiveNumber);
  app.add_option("--threads", o.threads, "planner threads")->capture_default_str()->check(CLI::Range(1, 256));
  CLI11_PARSE(app, argc, argv);

  try {
    read_run_file(o);
    if (o.task.empty() || o.preset.empty()) {
      std::fprintf(stderr, "error: no run.txt beside %s; give --task and --preset\n", o.checkpoint.c_str());
      return 2;
    }
    return programs::find_instance(o.task, o.preset).evaluate(o);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "error: %s\n", e.what());
    return 1;
  }
}
