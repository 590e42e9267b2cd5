// Every recipe of docs/recipes.md §2 as an agent: constructible, updating and planning,
// with the policy and the value the matrix says (each switch tested against the table),
// the training-loop differences of TD-MPC2 (policy steps in pretraining, no stored plans,
// no reanalysis), exact checkpoints and refusals across recipes, and a short TD-MPC2
// learning run.

#include <catch2/catch.hpp>

#include <filesystem>

#include "bmpc/agent.hpp"
#include "bmpc/env/point_mass.hpp"
#include "support/light_agent.hpp"
#include "support/seeds.hpp"

using namespace bmpc;
namespace fs = std::filesystem;
using Catch::Matchers::Contains;
using test::light_config;

namespace {

// The last Linear of policy k outputs μ_raw = `mean_raw` and s_raw = -20 (least σ)
// whatever its input: its samples sit at ±1, so the planner's slots show whose they are.
template <typename Model>
void constant_policy(Model& model, int k, float mean_raw) {
  using P = typename Model::Policy;
  constexpr int A = Model::action_dim;
  auto last = model.policy_params(k).tail(P::template LayerAt<2>::param_count);
  last.setZero();
  for (int i = 0; i < A; ++i) {
    last(P::template LayerAt<2>::weight_count + i) = mean_raw;
    last(P::template LayerAt<2>::weight_count + A + i) = -20.0f;
  }
}

template <Dims D>
void fill_random(Agent<D>& agent, int episodes) {
  PointMass env;
  for (int e = 0; e < episodes; ++e) {
    Episode<4, 2> ep;
    ep.begin(env.reset(static_cast<std::uint64_t>(e)));
    for (;;) {
      const auto& d = agent.act(ep.obs.col(ep.records() - 1), {.policy = ActingPolicy::random});
      const auto r = env.step(d.action);
      ep.append(r.observation, d.action, static_cast<float>(r.reward), d.mean, d.std, d.value);
      if (r.truncated) break;
    }
    agent.observe(ep);
  }
}

// The switches of one row of the matrix (docs/recipes.md §2).
struct Row {
  Recipe recipe;
  ValueInput value;
  int num_q, policies;
  ValueTarget target;
  PolicyObjective a, b;
  HeadKind a_head;
  int b_slots;              // of the light planner's 4 policy slots
  bool stores_plans;
  bool a_steps_in_pretraining;
};

template <Recipe R>
void check_row(const Row& row) {
  constexpr Dims D = recipe_dims(test::kLightDims, R);
  INFO("recipe " << names(R)[static_cast<int>(R)]);
  STATIC_REQUIRE(D.value == recipe_dims(Dims{}, R).value);
  CHECK(D.value == row.value);
  CHECK(D.num_q == row.num_q);
  CHECK(D.num_policies == row.policies);
  const AgentConfig config = apply_recipe(light_config(), R);
  CHECK(config.recipe == R);
  CHECK(config.learner.value_target == row.target);
  CHECK(config.learner.objective == row.a);
  if (row.policies == 2) CHECK(config.learner.b_objective == row.b);
  CHECK(config.model.policy.kind == row.a_head);
  CHECK(config.planner.b_pi_trajs == row.b_slots);
  CHECK(config.planner.terminal_policy == 0);

  Agent<D> agent(config, 2000);
  CHECK(agent.stores_plans() == row.stores_plans);
  constant_policy(agent.model(), 0, 5.0f);
  if constexpr (D.num_policies == 2) constant_policy(agent.model(), 1, -5.0f);

  // (2b) Which policy fills the planner's slots: A's first, B's last b_pi_trajs.
  const Observation<4> obs = PointMass{}.reset(3);
  agent.act(obs, {.first_step = true});
  const auto& slots = agent.planner().candidates(0);
  const int pi = config.planner.num_pi_trajs;
  for (int s = 0; s < pi; ++s) {
    INFO("slot " << s);
    if (s < pi - row.b_slots) CHECK(slots.col(s).minCoeff() > 0.5f);  // policy A
    else CHECK(slots.col(s).maxCoeff() < -0.5f);                       // policy B
  }

  // (2a) The value target samples policy A; pretraining steps only max-Q policies.
  fill_random(agent, 3);
  const nn::Arena<float> a_before = agent.model().policy_params(0);
  const nn::Arena<float> b_before = agent.model().policy_params(D.num_policies - 1);
  agent.update(UpdatePhase::pretraining);
  CHECK(agent.learner().trace().td_action.minCoeff() > 0.5f);
  CHECK((agent.model().policy_params(0) != a_before) == row.a_steps_in_pretraining);
  if constexpr (D.num_policies == 2) CHECK(agent.model().policy_params(1) == b_before);
  // Training updates step every policy; an imitating policy's scale is fed KL, a max-Q one's Q.
  for (int i = 0; i < 3; ++i) agent.update(UpdatePhase::training);
  CHECK(agent.model().policy_params(0) != a_before);
  if constexpr (D.num_policies == 2) {
    CHECK(agent.model().policy_params(1) != b_before);
    CHECK(agent.learner().policy_trace(1).kl.size() > 0);
    CHECK(agent.learner().policy_trace(0).q.size() > 0);
  }
  CHECK(agent.reanalyses() == 0);  // the first at the 10th training update
  for (int i = 0; i < 7; ++i) agent.update(UpdatePhase::training);
  CHECK(agent.reanalyses() == (row.stores_plans ? 1 : 0));
  CHECK(agent.weights_finite());
}

}  // namespace

TEST_CASE("every recipe of the matrix uses the policy and the value it says", "[recipes][agent]") {
  using enum Recipe;
  using enum ValueInput;
  using PO = PolicyObjective;
  using VT = ValueTarget;
  check_row<bmpc>({bmpc, state, 2, 1, VT::model_based, PO::imitation, PO::imitation, HeadKind::bmpc, 0, true, false});
  check_row<tdmpc2>({tdmpc2, state_action, 5, 1, VT::q_min, PO::max_q, PO::imitation, HeadKind::tdmpc2, 0, false, true});
  check_row<variant1>({variant1, state_action, 5, 2, VT::q_min, PO::max_q, PO::imitation, HeadKind::tdmpc2, 4, true, true});
  check_row<variant2>({variant2, state_action, 5, 2, VT::q_min, PO::max_q, PO::imitation, HeadKind::tdmpc2, 2, true, true});
  check_row<variant3>({variant3, state_action, 5, 1, VT::q_min, PO::imitation, PO::imitation, HeadKind::bmpc, 0, true, false});
  check_row<variant3_released>(
      {variant3_released, state_action, 2, 1, VT::q_avg, PO::imitation, PO::imitation, HeadKind::bmpc, 0, true, false});
}

TEST_CASE("TD-MPC2's defaults reproduce its configuration table", "[recipes][config]") {
  const AgentConfig t = apply_recipe(AgentConfig{}, Recipe::tdmpc2);
  const AgentConfig b = AgentConfig{};
  CHECK(recipe_dims(Dims{}, Recipe::tdmpc2).num_q == 5);
  CHECK(recipe_dims(Dims{}, Recipe::bmpc).num_q == 2);
  CHECK(t.model.policy.log_std == LogStdBounds{-10.0, 2.0});
  CHECK(b.model.policy.log_std == LogStdBounds{-3.0, 1.0});
  CHECK(b.model.policy.explore_log_std == LogStdBounds{-2.0, 1.0});
  CHECK_FALSE(t.model.episodic);
  CHECK(t.learner.termination_coef == 1.0);
  // Every other shared setting is the same in both.
  AgentConfig t_shared = t, b_shared = b;
  t_shared.recipe = b_shared.recipe = Recipe::bmpc;
  t_shared.model.policy = b_shared.model.policy;
  t_shared.learner.value_target = b_shared.learner.value_target;
  t_shared.learner.objective = b_shared.learner.objective;
  CHECK(t_shared == b_shared);
  CHECK(t.learner.entropy_coef == 1e-4);
  CHECK(t.planner.num_samples == 512);
  CHECK(t.planner.num_pi_trajs == 24);
  CHECK(t.batch_size == 256);
}

TEST_CASE("TD-MPC2's training loop: pretraining moves the policy and its scale, no plans are kept", "[recipes][agent]") {
  constexpr Dims D = recipe_dims(test::kLightDims, Recipe::tdmpc2);
  // Seed phases that end with an episode: the runs stop right after pretraining.
  AgentConfig tc = apply_recipe(light_config(), Recipe::tdmpc2);
  tc.seed_steps = 299;
  AgentConfig bc = light_config();
  bc.seed_steps = 149;
  Agent<D> tdmpc2(tc, 300);
  Agent<test::kLightDims> bmpc(bc, 150);
  const nn::Arena<float> t_policy = tdmpc2.model().policy_params(), b_policy = bmpc.model().policy_params();
  // Q heads whose values differ across states by more than the scale's floor of 1 from
  // the start (the zero-initialised heads would need longer to spread).
  using Q = typename Agent<D>::Model::Value;
  Rng rng(4);
  for (int q = 0; q < D.num_q; ++q) {
    float* last = tdmpc2.model().value_params(q) + Q::offsets[2];
    for (nn::Index i = 0; i < Q::template LayerAt<2>::weight_count; ++i) last[i] = static_cast<float>(rng.normal());
  }
  PointMass env;
  TrainerConfig run;
  run.eval_episodes = 0;
  run.total_steps = 300;
  Trainer(tdmpc2, env, env, run).run();
  run.total_steps = 150;
  Trainer(bmpc, env, env, run).run();
  CHECK(tdmpc2.total_updates() == 299);
  CHECK(tdmpc2.updates() == 0);  // all of them pretraining
  CHECK(bmpc.total_updates() == 149);
  // TD-MPC2's pretraining trained the policy and moved its Q scale (the Q range exceeds 1); BMPC's did neither.
  CHECK(tdmpc2.model().policy_params() != t_policy);
  CHECK(tdmpc2.learner().scale().value() > 1.0f);  // it only grows while the Q range exceeds 1
  CHECK(bmpc.model().policy_params() == b_policy);
  CHECK(bmpc.learner().scale().value() == 1.0f);

  // Training on: TD-MPC2 keeps no plan distributions and never reanalyses.
  AgentConfig longer = tc;
  longer.seed_steps = 120;
  Agent<D> agent(longer, 400);
  run.total_steps = 400;
  Trainer(agent, env, env, run).run();
  CHECK(agent.updates() > 200);
  CHECK(agent.reanalyses() == 0);
  for (const auto& span : agent.buffer().episodes()) {
    for (nn::Index i = 0; i < span.length; ++i) {
      const auto r = (span.start + i) % agent.buffer().capacity();
      CHECK(agent.buffer().expert_mean(r).array().isNaN().all());
      CHECK(std::isnan(agent.buffer().expert_value(r)));
    }
  }
}

TEST_CASE("checkpoints of every recipe round-trip exactly; another recipe's are refused", "[recipes][checkpoint]") {
  const fs::path dir = fs::temp_directory_path() / ("bmpc_recipes_" + std::to_string(::getpid()));
  fs::create_directories(dir);
  auto round_trip = [&]<Recipe R>() {
    constexpr Dims D = recipe_dims(test::kLightDims, R);
    INFO("recipe " << names(R)[static_cast<int>(R)]);
    const AgentConfig config = apply_recipe(light_config(), R);
    Agent<D> agent(config, 2000);
    fill_random(agent, 3);
    for (int i = 0; i < 12; ++i) agent.update();
    const fs::path file = dir / (std::string(names(R)[static_cast<int>(R)]) + ".bin");
    save_checkpoint(agent, file);
    Agent<D> restored(config, 2000);
    load_checkpoint(restored, file);
    CHECK(restored.model().model_params() == agent.model().model_params());
    for (int k = 0; k < D.num_policies; ++k) {
      CHECK(restored.model().policy_params(k) == agent.model().policy_params(k));
      CHECK(restored.learner().scale(k).value() == agent.learner().scale(k).value());
      CHECK(restored.learner().policy_adam(k).exp_avg == agent.learner().policy_adam(k).exp_avg);
    }
    CHECK(restored.learner().target_value_params() == agent.learner().target_value_params());
    agent.update();
    restored.update();
    CHECK(restored.model().model_params() == agent.model().model_params());
    CHECK(restored.model().policy_params(D.num_policies - 1) == agent.model().policy_params(D.num_policies - 1));
    return file;
  };
  round_trip.template operator()<Recipe::bmpc>();
  const fs::path tdmpc2_file = round_trip.template operator()<Recipe::tdmpc2>();
  round_trip.template operator()<Recipe::variant1>();
  round_trip.template operator()<Recipe::variant2>();
  round_trip.template operator()<Recipe::variant3>();
  round_trip.template operator()<Recipe::variant3_released>();
  // Variant 3 has TD-MPC2's sizes: the recipe recorded in the file tells them apart.
  constexpr Dims D = recipe_dims(test::kLightDims, Recipe::variant3);
  Agent<D> v3(apply_recipe(light_config(), Recipe::variant3), 2000);
  CHECK_THROWS_WITH(load_checkpoint(v3, tdmpc2_file),
                    Contains("it was trained with the recipe tdmpc2, this agent runs variant3"));
  Agent<test::kLightDims> bmpc(light_config(), 2000);
  CHECK_THROWS_WITH(load_checkpoint(bmpc, tdmpc2_file), Contains("q_value=1") && Contains("num_q=5"));
  fs::remove_all(dir);
}

TEST_CASE("TD-MPC2 learns the point mass in a short run", "[recipes][learning]") {
  // Random actions earn 6.8 over 50-step episodes (tests/env); 1,000 steps of the light
  // agent with the TD-MPC2 recipe. Measured over learner seeds 1-12 on an AMD EPYC
  // family 26 (AVX-512), libxsmm and Eigen kernels: MPC 25.5-40.2 (seeds 1-8 of an AVX2
  // build, -march=x86-64-v3: 26.9-40.1), against 8.6-10.4 with the model's learning rate
  // 0; 2 of seeds 1-3 must beat random by 15.
  constexpr double kRandomReturn = 6.8;
  constexpr Dims D = recipe_dims(test::kLightDims, Recipe::tdmpc2);
  const auto votes = test::run_seeds(2, 3, [&](std::uint64_t seed, std::ostream& out) {
    const auto r = test::short_point_mass_run<D>(apply_recipe(light_config(seed), Recipe::tdmpc2));
    out << "MPC " << r.mpc << ", network policy " << r.network;
    return r.mpc > kRandomReturn + 15.0;
  });
  INFO(votes.log);
  CHECK(votes.passed >= 2);
}
