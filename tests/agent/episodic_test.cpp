// Tasks that terminate (docs/algorithm.md §8): without the episodic option a
// termination is refused with a sentence naming it; with it, the flags are stored and
// sampled, and the value of a state next to termination is learned near its true value,
// far from what bootstrapping through the termination would give.

#include <catch2/catch.hpp>

#include <cmath>

#include "bmpc/agent.hpp"
#include "support/light_agent.hpp"
#include "support/seeds.hpp"

using namespace bmpc;
using Catch::Matchers::Contains;

namespace {

// A corridor of N = 6 cells walked one cell per step whatever the action, reward 1 per
// step, terminating on reaching cell N. From cell x the return is Σ_{k < N - x} γ^k =
// (1 - γ^{N - x}) / (1 - γ): 1 next to the end. Bootstrapping through the termination
// would give about 1 / (1 - γ) = 20 (γ = 0.95) there instead.
struct Corridor {
  static constexpr int obs_dim = 2, action_dim = 1, length = 6;
  int x = 0;
  Observation<2> observe() const {
    Observation<2> o;
    o << static_cast<float>(x) / length, static_cast<float>(x == length - 1);
    return o;
  }
  Observation<2> reset(std::uint64_t) {
    x = 0;
    return observe();
  }
  StepResult<2> step(const ActionVector<1>&) {
    ++x;
    StepResult<2> r{observe(), 1.0, x == length, false};
    return r;
  }
};

constexpr Dims kCorridorDims{.obs = 2, .action = 1, .latent = 16, .mlp = 32, .enc = 16};

AgentConfig corridor_config(std::uint64_t seed = 1) {
  AgentConfig c = test::light_config(seed);
  c.episode_length = 50;  // γ = 0.95; episodes end by termination after 6 steps
  c.seed_steps = 200;
  c.model.episodic = true;
  return c;
}

// The learned value V(encoder(obs)) at cell x (the mean of the two members).
template <typename A>
double learned_value(A& agent, int x) {
  Corridor env;
  env.x = x;
  auto ws = agent.model().make_workspace(1);
  nn::Batch<float, 16> z(16, 1);
  nn::Batch<float, 1> v(1, 1);
  agent.model().encode(env.observe(), z, ws);
  Rng rng(1);
  agent.model().value(z, v, ws, rng);
  return v(0, 0);
}

}  // namespace

TEST_CASE("a termination without the episodic option is refused with a sentence naming it", "[episodic]") {
  AgentConfig config = corridor_config();
  config.model.episodic = false;
  Agent<kCorridorDims> agent(config, 300);
  Corridor env;
  TrainerConfig run;
  run.total_steps = 300;
  run.eval_episodes = 0;
  Trainer trainer(agent, env, env, run);
  CHECK_THROWS_WITH(trainer.run(), Contains("ended an episode in a terminal state at step 5") &&
                                       Contains("set ModelConfig::episodic"));
}

TEST_CASE("the termination flag is stored, sampled and learned from", "[episodic][slow]") {
  // Learned outcomes of 3,000 steps depend on the random stream. Measured over learner
  // seeds 1-16 on an AMD EPYC family 26 (AVX-512), libxsmm and Eigen kernels: V(cell 5)
  // 0.85-1.06, V(cell 0) 4.14-5.53 (true 5.30), but one run in 32 (libxsmm, seed 1) had
  // its termination head miss the last cell's one-step latent after a late gradient spike
  // (V(cell 5) 2.16). Seeds 1-8 of an AVX2 build (-march=x86-64-v3), both kernels: all
  // learn, V(cell 5) 0.81-1.27, V(cell 0) 4.01-5.16. So 2 of seeds 1-3 must learn, V(cell
  // 0) within 25%.
  const auto votes = test::run_seeds(2, 3, [](std::uint64_t seed, std::ostream& out) {
    Agent<kCorridorDims> agent(corridor_config(seed), 3000);
    Corridor env;
    TrainerConfig run;
    run.total_steps = 3000;
    run.eval_every = 100000;
    run.eval_episodes = 1;
    Trainer trainer(agent, env, env, run);
    trainer.run();
    // Episodes of 6 steps, each ending with a flag on its last record only (every seed).
    for (const auto& span : agent.buffer().episodes()) {
      REQUIRE(span.length == Corridor::length + 1);
      for (nn::Index i = 1; i < span.length; ++i) {
        CHECK(agent.buffer().terminated((span.start + i) % agent.buffer().capacity()) ==
              (i + 1 == span.length ? 1.0f : 0.0f));
      }
    }
    CHECK(trainer.last_eval(ActingPolicy::planner).mean == Corridor::length);
    const double gamma = agent.model().discount();
    REQUIRE(gamma == Approx(0.95));
    auto truth = [&](int x) { return (1.0 - std::pow(gamma, Corridor::length - x)) / (1.0 - gamma); };
    const double last = learned_value(agent, Corridor::length - 1);
    const double first = learned_value(agent, 0);
    // The termination head predicts the end of the corridor from the last cell's imagined
    // next latent, and not from the first cell's.
    Corridor cell;
    auto ws = agent.model().make_workspace(2);
    nn::Batch<float, 16> z(16, 2), z_next(16, 2);
    nn::Batch<float, 2> obs(2, 2);
    cell.x = Corridor::length - 1;
    obs.col(0) = cell.observe();
    cell.x = 0;
    obs.col(1) = cell.observe();
    agent.model().encode(obs, z, ws);
    agent.model().next(z, nn::Batch<float, 1>::Zero(1, 2), z_next, ws);
    nn::Batch<float, 1> done(1, 2);
    agent.model().termination(z_next, done, ws);
    out << "V(cell " << Corridor::length - 1 << ") " << last << " (true 1, bootstrapped ~20), V(cell 0) " << first
        << " (true " << truth(0) << "), termination after the last cell " << done(0, 0) << " (1), after the first "
        << done(0, 1) << " (0)";
    return std::abs(last - truth(Corridor::length - 1)) < 0.3 && std::abs(first - truth(0)) < 0.25 * truth(0) &&
           done(0, 0) == 1.0f && done(0, 1) == 0.0f;
  });
  INFO(votes.log);
  CHECK(votes.passed >= 2);
}
