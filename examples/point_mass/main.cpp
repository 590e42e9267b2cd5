// Trains BMPC on the point-mass toy environment, with progress on the terminal, CSV
// metrics, a checkpoint and an exported policy (policy.bin) in the output directory.
// --preset 1m trains TD-MPC2's 1M model, which examples/deploy runs at 50 Hz.
//
//   bmpc_point_mass [--preset point_mass|1m] [--steps N] [--seed S] [--threads T] [--out DIR] [--resume FILE]

#include "command_line.hpp"
#include <bmpc/bmpc.hpp>
#include <cstdio>
#include <exception>
#include <string>
#include <unistd.h>

#include "point_mass/dims.hpp"

namespace {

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
  bmpc::Trainer trainer(agent, train_env, eval_env, run);
  bmpc::ProgressLine progress(stdout, isatty(fileno(stdout)) != 0, 5.0);
  trainer.add_observer(progress);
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
  CLI::App app{"Trains BMPC on the point-mass toy environment."};
  app.add_option("--preset", preset, "model sizes: point_mass (small) or 1m (TD-MPC2's 1M model)")
      ->capture_default_str()->check(CLI::IsMember({"point_mass", "1m"}));
  app.add_option("--steps", o.steps, "agent steps")->capture_default_str()->check(CLI::Range(1L, 1L << 40));
  app.add_option("--seed", o.seed, "seed of the agent and the environment")->capture_default_str()
      ->check(CLI::Range(0L, 1L << 40));
  app.add_option("--threads", o.threads, "threads of the planner and the update")->capture_default_str()->check(CLI::Range(1L, 256L));
  app.add_option("--out", o.out, "output folder")->capture_default_str();
  app.add_option("--resume", o.resume, "continue from this checkpoint")->check(CLI::ExistingFile);
  if (const int code = examples::parse_command_line(app, argc, argv); code >= 0) return code;
  if (preset == "point_mass") return train<examples::point_mass_dims>(o);
  return train<bmpc::Preset1M<4, 2>>(o);
} catch (const std::exception& e) {
  std::fprintf(stderr, "error: %s\n", e.what());
  return examples::kExitError;
}
