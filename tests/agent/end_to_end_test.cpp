// BMPC learns the point-mass task within a CI-sized budget.

#include <catch2/catch.hpp>

#include "bmpc/agent.hpp"
#include "bmpc/env/point_mass.hpp"
#include "support/light_agent.hpp"
#include "support/seeds.hpp"

using namespace bmpc;

TEST_CASE("BMPC learns to reach the target", "[agent][learning][full]") {
  // Reference returns over 50-step episodes (maximum 50), measured over 20 episodes in
  // tests/env: a uniformly random policy earns 6.8, the hand-tuned PD controller 44.0.
  // BMPC reached 46.8 (MPC) and 45.8 (network policy) here, in 40 s. One seed suffices:
  // over learner seeds 1-8 on an AMD EPYC family 26 (AVX-512), libxsmm and Eigen kernels,
  // MPC gave 42.3-46.8 and the network policy 44.7-46.6, 4.9 and 9.5 above the bounds
  // (AVX2 build, -march=x86-64-v3: 41.7-46.9 and 44.9-46.6).
  constexpr double kRandomReturn = 6.8;
  constexpr double kPdReturn = 44.0;
  constexpr Dims kDims{.obs = 4, .action = 2, .latent = 32, .mlp = 64, .enc = 32};
  AgentConfig config;
  config.episode_length = 50;
  config.seed_steps = 500;
  config.planner.num_samples = 256;  // half the default samples and elites: CI budget
  config.planner.num_elites = 32;
  config.planner.num_pi_trajs = 12;
  Agent<kDims> agent(config, 1200);
  PointMass train_env, eval_env;
  TrainerConfig run;
  run.total_steps = 1200;
  run.eval_every = 100000;  // at step 0 and at the end
  run.eval_episodes = 10;
  Trainer trainer(agent, train_env, eval_env, run);
  trainer.run();
  const double mpc = trainer.last_eval(ActingPolicy::planner).mean;
  const double policy = trainer.last_eval(ActingPolicy::network).mean;
  INFO("MPC " << mpc << ", network policy " << policy);
  CHECK(mpc > kRandomReturn + 20.0);
  CHECK(mpc > 0.85 * kPdReturn);
  CHECK(policy > 0.8 * kPdReturn);  // BMPC's network policy is close to its planner
}

TEST_CASE("a short run with a light planner learns", "[agent][learning][short]") {
  // 1,000 steps of the light agent. Random actions earn 6.8. Measured over learner seeds
  // 1-12 on an AMD EPYC family 26 (AVX-512), libxsmm and Eigen kernels: MPC 22.8-38.6, the
  // network policy 17.8-43.8 (one run in 24 under 21.8); over seeds 1-8 of an AVX2 build
  // (-march=x86-64-v3), both kernels: MPC 23.9-40.5, the policy 10.4-45.3 (seed 4 under
  // 21.8 with both); against MPC 9.2-17.2 with the model's learning rate 0. So 2 of seeds
  // 1-3 must beat random by 15 with both.
  constexpr double kRandomReturn = 6.8;
  const auto votes = test::run_seeds(2, 3, [](std::uint64_t seed, std::ostream& out) {
    const auto r = test::short_point_mass_run<test::kLightDims>(test::light_config(seed));
    out << "MPC " << r.mpc << ", network policy " << r.network;
    return r.mpc > kRandomReturn + 15.0 && r.network > kRandomReturn + 15.0;
  });
  INFO(votes.log);
  CHECK(votes.passed >= 2);
}
