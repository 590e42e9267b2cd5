// Trains BMPC on the point-mass toy environment, with progress on the terminal, CSV
// metrics, a checkpoint and an exported policy (policy.bin) in the output directory.
// --preset 1m trains TD-MPC2's 1M model, which examples/deploy runs at 50 Hz.
//
//   bmpc_point_mass [--preset point_mass|1m] [--steps N] [--seed S] [--threads T] [--out DIR] [--resume FILE]

#include <bmpc/bmpc.hpp>
#include <cstdio>
#include <cstdlib>
#include <exception>
#include <string>
#include <unistd.h>

#include "point_mass/dims.hpp"

namespace {

long number(const char* flag, const char* value) {
  char* end = nullptr;
  const long v = std::strtol(value, &end, 10);
  if (end == value || *end != '\0' || v < 0) {
    std::fprintf(stderr, "%s needs a non-negative integer, got '%s'\n", flag, value);
    std::exit(2);
  }
  return v;
}

struct Options {
  long steps = 2000, seed = 1, threads = 2;
  std::string out = "out/point_mass", resume;
};

template <bmpc::Dims kDims>
int train(const Options& o) {
  const long steps = o.steps, seed = o.seed, threads = o.threads;
  const std::string& out = o.out;
  const std::string& resume = o.resume;
  bmpc::AgentConfig config;
  config.episode_length = 50;
  config.seed_steps = 500;
  config.seed = static_cast<std::uint64_t>(seed);
  bmpc::ThreadPool pool(static_cast<int>(threads));
  bmpc::Agent<kDims> agent(config, steps, pool);

  bmpc::PointMass train_env, eval_env;
  bmpc::TrainerConfig run;
  run.total_steps = steps;
  run.eval_every = 1000;
  run.eval_episodes = 5;
  run.output_dir = out;
  run.env_seed = static_cast<std::uint64_t>(seed) * 100000;
  run.progress_is_terminal = isatty(fileno(stdout)) != 0;
  run.progress_interval = 5.0;
  bmpc::Trainer trainer(agent, train_env, eval_env, run);
  if (!resume.empty()) trainer.resume(resume);

  std::printf("BMPC on point-mass (obs 4, action 2, 50-step episodes, return in [0, 50]) for %ld steps\n", steps);
  trainer.run();
  std::printf("final evaluation: MPC policy %.1f ± %.1f, network policy %.1f ± %.1f\n",
              trainer.last_eval(bmpc::ActingPolicy::planner).mean, trainer.last_eval(bmpc::ActingPolicy::planner).std,
              trainer.last_eval(bmpc::ActingPolicy::network).mean, trainer.last_eval(bmpc::ActingPolicy::network).std);
  std::printf("metrics: %s\ncheckpoint: %s\npolicy: %s\n", trainer.metrics_path().c_str(),
              trainer.checkpoint_path().c_str(), trainer.policy_path().c_str());
  return 0;
}

}  // namespace

int main(int argc, char** argv) try {
  Options o;
  std::string preset = "point_mass";
  for (int i = 1; i < argc; ++i) {
    const std::string arg = argv[i];
    if (i + 1 < argc && arg == "--steps") o.steps = number("--steps", argv[++i]);
    else if (i + 1 < argc && arg == "--seed") o.seed = number("--seed", argv[++i]);
    else if (i + 1 < argc && arg == "--threads") o.threads = number("--threads", argv[++i]);
    else if (i + 1 < argc && arg == "--out") o.out = argv[++i];
    else if (i + 1 < argc && arg == "--resume") o.resume = argv[++i];
    else if (i + 1 < argc && arg == "--preset") preset = argv[++i];
    else {
      std::fprintf(stderr, "usage: %s [--preset point_mass|1m] [--steps N] [--seed S] [--threads T] [--out DIR] [--resume FILE]\n", argv[0]);
      return 2;
    }
  }
  if (preset == "point_mass") return train<examples::point_mass_dims>(o);
  if (preset == "1m") return train<bmpc::Preset1M<4, 2>>(o);
  std::fprintf(stderr, "unknown preset '%s' (known: point_mass, 1m)\n", preset.c_str());
  return 2;
} catch (const std::exception& e) {
  std::fprintf(stderr, "error: %s\n", e.what());
  return 1;
}
