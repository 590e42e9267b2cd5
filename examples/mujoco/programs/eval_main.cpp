// bmpc-eval: loads a bmpc-train checkpoint and reports the mean ± std return of the MPC
// policy and of the network policy over N episodes.

#include <cstdio>
#include <exception>
#include <fstream>
#include <string>

#include "programs/cli.hpp"

int main(int argc, char** argv) {
  programs::EvalOptions o;
  CLI::App app{"Evaluates a bmpc-train checkpoint with the MPC policy and the network policy."};
  programs::add_eval_options(app, o);
  CLI11_PARSE(app, argc, argv);

  try {
    std::ifstream run_txt(programs::run_file(o.checkpoint.parent_path()));
    programs::read_run_text(run_txt, o);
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
