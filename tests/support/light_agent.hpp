#pragma once
// The small point-mass agent of the agent and reliability tests: the defaults
// with a lighter planner and 50-step episodes, so that whole runs (pretraining,
// planning, reanalysis, evaluation, checkpoints) take seconds.

#include <cstdint>
#include <filesystem>

#include "bmpc/agent.hpp"
#include "bmpc/env/point_mass.hpp"

namespace bmpc::test {

inline constexpr Dims kLightDims{.obs = 4, .action = 2, .latent = 16, .mlp = 32, .enc = 16};

inline AgentConfig light_config(std::uint64_t seed = 1) {
  AgentConfig c;
  c.episode_length = 50;
  c.seed_steps = 120;
  c.batch_size = 32;
  c.planner.num_samples = 64;
  c.planner.num_elites = 8;
  c.planner.num_pi_trajs = 4;
  c.planner.iterations = 2;
  c.seed = seed;
#ifdef BMPC_TEST_UNDER_SANITIZERS
  // The same code paths with less arithmetic: the sanitizers check every access, and a
  // tenth of the work keeps their build's tests within minutes.
  c.batch_size = 8;
  c.reanalyze_batch_size = 4;
  c.planner.num_samples = 16;
  c.planner.num_elites = 4;
#endif
  return c;
}

/// A quiet run of `steps` steps that writes its files to `out`, without timing columns:
/// evaluations every 200 steps, a checkpoint every 100.
inline TrainerConfig quiet_run(long steps, const std::filesystem::path& out = {}) {
  TrainerConfig run;
  run.total_steps = steps;
  run.eval_every = 200;
  run.eval_episodes = 2;
  run.checkpoint_every = 100;
  run.output_dir = out;
  run.timing_columns = false;
  return run;
}

/// The mean evaluation returns of a run's two policies.
struct PolicyReturns {
  double mpc = 0, network = 0;
};

/// The learning tests' short point-mass run: 1,000 steps of an agent of sizes D with
/// `config` (300 at random, batches of 64), then 5 evaluation episodes of each policy.
template <Dims D>
PolicyReturns short_point_mass_run(AgentConfig config) {
  config.seed_steps = 300;
  config.batch_size = 64;
  Agent<D> agent(config, 1000);
  PointMass train_env, eval_env;
  TrainerConfig run;
  run.total_steps = 1000;
  run.eval_every = 100000;
  run.eval_episodes = 5;
  Trainer trainer(agent, train_env, eval_env, run);
  trainer.run();
  return {trainer.last_eval(ActingPolicy::planner).mean, trainer.last_eval(ActingPolicy::network).mean};
}

}  // namespace bmpc::test
