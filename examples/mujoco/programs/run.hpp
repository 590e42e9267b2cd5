#pragma once
// Training and evaluation of one agent instantiation on a MuJoCo task; included only by
// the generated instance files, so that each agent is compiled once, in its own unit.

#include <bmpc/bmpc.hpp>

#include <cstdio>
#include <fstream>
#include <memory>
#include <unistd.h>

#include "dmc/control_env.hpp"
#include "programs/options.hpp"
#include "programs/presets.hpp"

namespace programs {

template <int Obs, int Act>
bmpc::AgentConfig agent_config(long seed, int threads, long seed_steps = -1) {
  bmpc::AgentConfig config;
  config.seed_steps = seed_steps;
  config.episode_length = dmc::kAgentStepsPerEpisode;
  config.seed = static_cast<std::uint64_t>(seed);
  config.planner.threads = threads;
  return config;
}

inline void print_eval(const char* what, const bmpc::EvalResult& mpc, const bmpc::EvalResult& policy) {
  std::printf("%s: MPC policy %.1f ± %.1f, network policy %.1f ± %.1f (%d episodes each)\n", what, mpc.mean,
              mpc.std, policy.mean, policy.std, mpc.episodes);
}

template <int Obs, int Act, bmpc::Dims D>
int train(const TrainOptions& o) {
  using Env = dmc::DmcEnv<Obs, Act>;
  Env train_env = dmc::make_dmc_env<Obs, Act>(o.task);
  Env eval_env = dmc::make_dmc_env<Obs, Act>(o.task);
  auto agent = std::make_unique<bmpc::Agent<Env, D>>(agent_config<Obs, Act>(o.seed, o.threads, o.seed_steps), o.steps);

  bmpc::TrainerConfig run;
  run.total_steps = o.steps;
  run.eval_every = o.eval_every;
  run.eval_episodes = o.eval_episodes;
  run.output_dir = o.out;
  run.checkpoint_every = o.checkpoint_every;
  run.stop_at = o.stop_at;
  run.env_seed = static_cast<std::uint64_t>(o.seed) * 1'000'003ull;
  run.progress_is_terminal = isatty(fileno(stdout)) != 0;
  run.progress_interval = 15.0;
  run.timing_columns = !o.no_timing;
  bmpc::Trainer<Env, D> trainer(*agent, train_env, eval_env, run);
  if (!o.resume.empty()) trainer.resume(o.resume);

  std::filesystem::create_directories(o.out);
  std::ofstream(run_file(o.out)) << "task=" << o.task << "\npreset=" << o.preset << "\nsteps=" << o.steps
                                 << "\nseed=" << o.seed << '\n';
  std::printf("BMPC on %s (obs %d, action %d, preset %s: latent %d, mlp %d, enc %d), %ld steps, seed %ld, %d threads\n",
              o.task.c_str(), Obs, Act, o.preset.c_str(), D.latent, D.mlp, D.enc, o.steps, o.seed, o.threads);
  std::fflush(stdout);
  if (trainer.state().step >= o.steps) {
    std::printf("the checkpoint is at step %lld: this run of %ld steps is complete (raise --steps to continue)\n",
                static_cast<long long>(trainer.state().step), o.steps);
    return 0;
  }
  trainer.run();
  if (trainer.state().step < o.steps) {
    std::printf("stopped at step %lld of %ld; continue with --resume %s\n",
                static_cast<long long>(trainer.state().step), o.steps, trainer.checkpoint_path().c_str());
  } else {
    print_eval("final evaluation", trainer.last_eval(bmpc::ActingPolicy::planner),
               trainer.last_eval(bmpc::ActingPolicy::network));
  }
  std::printf("metrics: %s\ncheckpoint: %s\n", trainer.metrics_path().c_str(), trainer.checkpoint_path().c_str());
  return 0;
}

template <int Obs, int Act, bmpc::Dims D>
int evaluate(const EvalOptions& o) {
  using Env = dmc::DmcEnv<Obs, Act>;
  Env env = dmc::make_dmc_env<Obs, Act>(o.task);
  // A checkpoint of any run length loads: its newest stored episodes move into this
  // agent's two-episode buffer, which evaluation does not use.
  auto agent = std::make_unique<bmpc::Agent<Env, D>>(agent_config<Obs, Act>(o.seed, o.threads),
                                                     2L * dmc::kAgentStepsPerEpisode);
  bmpc::TrainerConfig run;
  run.eval_episodes = o.episodes;
  run.progress = nullptr;
  bmpc::Trainer<Env, D> trainer(*agent, env, env, run);
  trainer.resume(o.checkpoint);
  std::printf("%s at step %lld (%s, preset %s)\n", o.checkpoint.c_str(), static_cast<long long>(trainer.state().step),
              o.task.c_str(), o.preset.c_str());
  const auto mpc = trainer.evaluate(bmpc::ActingPolicy::planner);
  const auto policy = trainer.evaluate(bmpc::ActingPolicy::network);
  print_eval("evaluation", mpc, policy);
  return 0;
}

}  // namespace programs
