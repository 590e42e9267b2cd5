// The agent (acting, lazy reanalyze), checkpoints (format, failure modes, atomic save)
// and resuming a stopped run exactly.

#include <catch2/catch.hpp>

#include <filesystem>
#include <fstream>
#include <string>
#include <thread>

#include "bmpc/agent.hpp"
#include "bmpc/env/point_mass.hpp"
#include "distributed/in_process_group.hpp"
#include "support/light_agent.hpp"

using namespace bmpc;
namespace fs = std::filesystem;

namespace {
constexpr Dims kDims = test::kLightDims;
using TestAgent = Agent<kDims>;
using test::light_config;

void fill(TestAgent& agent, int episodes, std::uint64_t seed = 0) {
  PointMass env;
  for (int e = 0; e < episodes; ++e) {
    Episode<4, 2> ep;
    ep.begin(env.reset(seed + e));
    for (;;) {
      const auto& d = agent.act(ep.obs.col(ep.records() - 1), {.policy = ActingPolicy::random, .first_step = ep.records() == 1});
      const auto r = env.step(d.action);
      ep.append(r.observation, d.action, static_cast<float>(r.reward), d.mean, d.std, d.value);
      if (r.truncated) break;
    }
    agent.observe(ep);
  }
}

fs::path temp_dir(const std::string& name) {
  const fs::path dir = fs::temp_directory_path() / ("bmpc_test_" + name + "_" + std::to_string(::getpid()));
  fs::remove_all(dir);
  fs::create_directories(dir);
  return dir;
}
}  // namespace

TEST_CASE("agent defaults follow docs/algorithm.md", "[agent][config]") {
  const AgentConfig c = AgentConfig{}.resolved(1'000'000);
  CHECK(c.seed_steps == 2500);
  CHECK(c.model.discount == Approx(0.99).epsilon(1e-12));  // one discount: the model's, read by the planner
  CHECK(c.batch_size == 256);
  CHECK(c.reanalyze_interval == 10);
  CHECK(c.reanalyze_batch_size == 20);
  CHECK(c.reanalyze_horizon == 3);
  CHECK(c.buffer_capacity >= 1'000'000);
  AgentConfig bad;
  bad.reanalyze_horizon = 4;
  CHECK_THROWS_AS(bad.resolved(1000), ConfigError);
  bad = AgentConfig{};
  bad.planner.num_elites = 1000;
  CHECK_THROWS_AS(bad.resolved(1000), ConfigError);
}

TEST_CASE("acting: random, planner and network policy", "[agent]") {
  TestAgent agent(light_config(), 1000);
  const Observation<4> obs = PointMass{}.reset(1);
  const auto random = agent.act(obs, {.policy = ActingPolicy::random, .first_step = true});
  CHECK((random.action.array().abs() <= 1.0f).all());
  CHECK(std::isnan(random.value));
  const auto planned = agent.act(obs, {.policy = ActingPolicy::planner, .first_step = true, .noise = Noise::none});
  CHECK(planned.action == planned.mean);  // eval: a = a*
  CHECK((planned.std.array() >= 0.05f).all());
  CHECK(std::isfinite(planned.value));
  const auto pi_a = agent.act(obs, {.policy = ActingPolicy::network, .first_step = true, .noise = Noise::none}).action;
  const auto pi_b = agent.act(obs, {.policy = ActingPolicy::network, .first_step = true, .noise = Noise::none}).action;
  CHECK(pi_a == pi_b);  // deterministic tanh(μ) in eval mode
  Observation<4> bad = obs;
  bad(2) = std::numeric_limits<float>::infinity();
  CHECK_THROWS_AS(agent.act(bad, {.first_step = true}), NumericError);
}

TEST_CASE("lazy reanalyze: every 10th non-pretraining update writes the plans back", "[agent]") {
  AgentConfig config = light_config();
  config.reanalyze_batch_size = 4;
  TestAgent agent(config, 2000);
  fill(agent, 4);
  for (int i = 0; i < 5; ++i) agent.update(UpdatePhase::pretraining);  // pretraining does not count
  CHECK(agent.updates() == 0);
  CHECK(agent.reanalyses() == 0);
  for (int i = 0; i < 9; ++i) agent.update();
  CHECK(agent.reanalyses() == 0);
  agent.update();
  CHECK(agent.updates() == 10);
  CHECK(agent.reanalyses() == 1);
  CHECK(agent.total_updates() == 15);
  // The reanalysed experts replaced the batch's and were written to the records of o_{t+1}.
  const auto& batch = agent.last_batch();
  const auto& records = agent.last_records();
  for (int t = 0; t < 3; ++t) {
    for (int s = 0; s < 4; ++s) {
      const auto j = t * batch.size + s;
      CHECK(agent.buffer().expert_mean(records(t + 1, s)) == batch.expert_mean.col(j));
      CHECK(agent.buffer().expert_std(records(t + 1, s)) == batch.expert_std.col(j));
      CHECK((batch.expert_std.col(j).array() >= 0.05f).all());  // a plan, not N(0, 1)
    }
  }
  // Sequences past the first four keep the buffer's (seed: N(0, 1)) experts.
  CHECK((batch.expert_std.col(5).array() == 1.0f).all());
}

TEST_CASE("an agent in bf16 plans with bf16 weights that follow its updates and loads; its updates stay fp32",
          "[agent][bf16]") {
  using Model = TestAgent::Model;
  AgentConfig config = light_config();
  config.reanalyze_batch_size = 0;  // no plans inside the updates: they must equal fp32's
  AgentConfig config16 = config;
  config16.precision = nn::Precision::bf16;
  TestAgent a32(config, 2000), a16(config16, 2000);
  CHECK(a32.model().precision() == nn::Precision::fp32);
  CHECK(a16.model().precision() == nn::Precision::bf16);
  fill(a32, 4);
  fill(a16, 4);
  for (int i = 0; i < 6; ++i) {
    a32.update();
    a16.update();
  }
  CHECK(a16.model().model_params() == a32.model().model_params());  // the targets were fp32
  CHECK(a16.model().policy_params() == a32.model().policy_params());

  // The same plan as a model whose bf16 weights were converted from these weights now,
  // and another than fp32's.
  const Observation<4> obs = PointMass{}.reset(3);
  ThreadPool pool(1);
  auto plan_with = [&](const Model& model) {
    Mppi<Model> planner(model, config.planner, pool, 1, 42);
    return planner.plan(model, obs, {.first_step = true, .noise = Noise::none});
  };
  auto converted_now = [](const Model& from) {
    Model m(from.config());
    m.copy_parameters_from(from);
    m.set_precision(nn::Precision::bf16);
    return m;
  };
  const auto plan16 = plan_with(a16.model());
  CHECK(plan16.mean == plan_with(converted_now(a16.model())).mean);
  CHECK(plan16.value == plan_with(converted_now(a16.model())).value);
  const auto plan32 = plan_with(a32.model());
  CHECK(plan16.value != plan32.value);
  CHECK(std::abs(plan16.value - plan32.value) < 0.05f * (1.0f + std::abs(plan32.value)));
  // The agent's own acting, planner and network policy, in bf16.
  const auto& planned = a16.act(obs, {.first_step = true, .noise = Noise::none});
  CHECK(planned.action.allFinite());
  CHECK((planned.action.array().abs() <= 1.0f).all());
  CHECK(std::isfinite(planned.value));
  const auto pi16 = a16.act(obs, {.policy = ActingPolicy::network, .first_step = true, .noise = Noise::none}).action;
  const auto pi32 = a32.act(obs, {.policy = ActingPolicy::network, .first_step = true, .noise = Noise::none}).action;
  CHECK(pi16 != pi32);
  CHECK((pi16 - pi32).cwiseAbs().maxCoeff() < 0.05f);

  // A checkpoint of the fp32 agent loaded into a bf16 one: its bf16 weights are the file's.
  const fs::path dir = temp_dir("bf16");
  save_training_checkpoint(a32, TrainerConfig{}, RunState{200, 4, 1, 1000}, dir / "agent.bin");
  TestAgent loaded(config16, 2000);
  load_training_checkpoint(loaded, dir / "agent.bin");
  CHECK(loaded.model().precision() == nn::Precision::bf16);
  CHECK(plan_with(loaded.model()).mean == plan_with(converted_now(a32.model())).mean);
  fs::remove_all(dir);

  // The setting in configuration text.
  CHECK(io::config_to_text(config16).find("precision = \"bf16\"") != std::string::npos);
  AgentConfig parsed;
  io::config_from_text(io::config_to_text(config16), parsed, "test");
  CHECK(parsed.precision == nn::Precision::bf16);
  CHECK_THROWS_AS(io::config_from_text("precision = \"fp16\"\n", parsed, "test"), ConfigError);
}

TEST_CASE("checkpoints: round trip, wrong sizes, truncation, corruption", "[agent][checkpoint]") {
  const fs::path dir = temp_dir("checkpoint");
  const fs::path file = dir / "agent.bin";
  TestAgent agent(light_config(), 2000);
  fill(agent, 3);
  for (int i = 0; i < 12; ++i) agent.update();
  save_training_checkpoint(agent, TrainerConfig{}, RunState{150, 3, 1, 1000}, file);
  CHECK_FALSE(fs::exists(dir / "agent.bin.tmp"));

  TestAgent restored(light_config(), 2000);
  const RunState run = load_training_checkpoint(restored, file);
  CHECK(run.step == 150);
  CHECK(run.episode == 3);
  CHECK(restored.model().model_params() == agent.model().model_params());
  CHECK(restored.model().policy_params() == agent.model().policy_params());
  CHECK(restored.learner().target_value_params() == agent.learner().target_value_params());
  CHECK(restored.learner().rest_adam().exp_avg_sq == agent.learner().rest_adam().exp_avg_sq);
  CHECK(restored.learner().policy_adam().step == agent.learner().policy_adam().step);
  CHECK(restored.learner().scale().value() == agent.learner().scale().value());
  CHECK(restored.rng() == agent.rng());
  CHECK(restored.updates() == 12);
  CHECK(restored.reanalyses() == 1);
  CHECK(restored.buffer().num_episodes() == 3);
  // Same state: the next update is identical.
  agent.update();
  restored.update();
  CHECK(restored.model().model_params() == agent.model().model_params());

  TestAgent fresh(light_config(), 2000);
  const auto before = fresh.model().model_params();
  auto expect_error = [&](const fs::path& path, const char* fragment) {
    try {
      load_checkpoint(fresh, path);
      FAIL("loaded " << path);
    } catch (const CheckpointError& e) {
      CHECK_THAT(e.what(), Catch::Matchers::Contains(fragment));
    }
    CHECK(fresh.model().model_params() == before);  // untouched
    CHECK(fresh.buffer().num_episodes() == 0);
  };

  SECTION("a run of another length: the buffer moves into the new capacity") {
    TestAgent longer(light_config(), 5000);
    REQUIRE(longer.buffer().capacity() != agent.buffer().capacity());
    load_checkpoint(longer, file);
    CHECK(longer.buffer().num_episodes() == 3);
    CHECK(longer.buffer().size() == agent.buffer().size());
    const auto& span = longer.buffer().episodes().back();
    const auto& old_span = agent.buffer().episodes().back();
    CHECK(longer.buffer().observation(span.start + 7) == agent.buffer().observation(old_span.start + 7));
    TestAgent same(light_config(), 2000);
    load_checkpoint(same, file);
    CHECK(longer.model().model_params() == same.model().model_params());
    TestAgent shorter(light_config(), 60);  // room for one episode: the newest is kept
    load_checkpoint(shorter, file);
    CHECK(shorter.buffer().num_episodes() == 1);
    // The one kept is the newest: its reset observation is the last stored episode's.
    CHECK(shorter.buffer().observation(shorter.buffer().episodes().front().start) ==
          agent.buffer().observation(old_span.start));
  }
  SECTION("other sizes") {
    Agent<Dims{.obs = 4, .action = 2, .latent = 24, .mlp = 32, .enc = 16}> other(light_config(), 2000);
    save_checkpoint(other, dir / "other.bin");
    expect_error(dir / "other.bin", "latent=24");
  }
  SECTION("truncated") {
    const auto size = fs::file_size(file);
    fs::copy_file(file, dir / "cut.bin");
    fs::resize_file(dir / "cut.bin", size / 2);
    expect_error(dir / "cut.bin", "truncated");
  }
  SECTION("corrupted") {
    fs::copy_file(file, dir / "bad.bin");
    std::fstream f(dir / "bad.bin", std::ios::in | std::ios::out | std::ios::binary);
    f.seekp(static_cast<std::streamoff>(fs::file_size(file) / 2));
    f.put('\x5a');
    f.close();
    expect_error(dir / "bad.bin", "checksum");
  }
  SECTION("missing or not a checkpoint") {
    expect_error(dir / "nothing.bin", "cannot open");
    std::ofstream(dir / "text.bin") << "hello, this is not a checkpoint at all";
    expect_error(dir / "text.bin", "not a bmpc checkpoint");
  }
  SECTION("a failed save leaves the previous checkpoint intact") {
    const auto size = fs::file_size(file);
    fs::create_directories(dir / "blocked.bin.tmp");  // the temporary file cannot be created
    CHECK_THROWS_AS(save_checkpoint(agent, dir / "blocked.bin"), Error);
    fs::copy_file(file, dir / "keep.bin");
    fs::create_directories(dir / "keep.bin.tmp");
    CHECK_THROWS_AS(save_checkpoint(agent, dir / "keep.bin"), Error);
    CHECK(fs::file_size(dir / "keep.bin") == size);
    TestAgent again(light_config(), 2000);
    CHECK_NOTHROW(load_checkpoint(again, dir / "keep.bin"));
  }
  fs::remove_all(dir);
}

TEST_CASE("a stopped and resumed run continues exactly as an uninterrupted one", "[agent][checkpoint]") {
  const fs::path dir = temp_dir("resume");
  AgentConfig config = light_config();
  config.reanalyze_batch_size = 4;
  TrainerConfig run;
  run.total_steps = 400;
  run.eval_every = 150;
  run.eval_episodes = 1;

  // Uninterrupted.
  TestAgent whole(config, run.total_steps);
  PointMass env_a;
  run.output_dir = dir / "whole";
  Trainer trainer_a(whole, env_a, env_a, run);
  trainer_a.run();

  // Stopped at the first episode end at or after step 200, then resumed in a new agent.
  TestAgent first(config, run.total_steps);
  PointMass env_b;
  TrainerConfig part = run;
  part.output_dir = dir / "parts";
  part.stop_at = 200;
  Trainer trainer_b(first, env_b, env_b, part);
  trainer_b.run();
  CHECK(trainer_b.state().step == 200);

  TestAgent second(config, run.total_steps);
  PointMass env_c;
  part.stop_at = -1;
  Trainer trainer_c(second, env_c, env_c, part);
  trainer_c.resume(dir / "parts" / "checkpoint.bin");
  CHECK(trainer_c.state().step == 200);
  trainer_c.run();

  CHECK(trainer_c.state().step == trainer_a.state().step);
  CHECK(second.model().model_params() == whole.model().model_params());
  CHECK(second.model().policy_params() == whole.model().policy_params());
  CHECK(second.learner().target_value_params() == whole.learner().target_value_params());
  CHECK(second.total_updates() == whole.total_updates());
  CHECK(second.rng() == whole.rng());
  // The resumed metrics file continues the first part's.
  std::ifstream metrics(dir / "parts" / "metrics.csv");
  int headers = 0, rows = 0;
  for (std::string line; std::getline(metrics, line);) (line.rfind("kind,", 0) == 0 ? headers : rows)++;
  CHECK(headers == 1);
  CHECK(rows > 8);
  fs::remove_all(dir);
}

namespace {
// Point mass whose observation (or reward) turns non-finite at a given step.
struct Faulty : PointMass {
  int fault_at = 30, steps = 0;
  bool bad_reward = false;
  Observation<4> reset(std::uint64_t seed) {
    steps = 0;
    return PointMass::reset(seed);
  }
  StepResult<4> step(const ActionVector<2>& a) {
    auto r = PointMass::step(a);
    if (++steps == fault_at) {
      if (bad_reward) {
        r.reward = std::numeric_limits<double>::infinity();
      } else {
        r.observation(1) = std::numeric_limits<float>::quiet_NaN();
      }
    }
    return r;
  }
};
}  // namespace

TEST_CASE("a non-finite observation or reward from the environment names the step", "[agent]") {
  const bool bad_reward = GENERATE(false, true);
  Agent<kDims> agent(light_config(), 500);
  Faulty env;
  env.bad_reward = bad_reward;
  TrainerConfig run;
  run.total_steps = 500;
  run.eval_episodes = 0;
  run.max_dropped_in_a_row = 1;
  Trainer trainer(agent, env, env, run);
  try {
    trainer.run();
    FAIL("no error");
  } catch (const NumericError& e) {
    CHECK_THAT(e.what(), Catch::Matchers::Contains(bad_reward ? "non-finite reward at step 29"
                                                              : "non-finite observation at step 29"));
  }
}

TEST_CASE("agents on two ranks start from rank 0's weights and notice weights that differ", "[agent][distributed]") {
  test::InProcessGroup group(2);
  AgentConfig second = light_config();
  second.seed = 2;  // each rank its own seeds
  TestAgent a(light_config(), 600), b(second, 600);
  REQUIRE(a.model().model_params() != b.model().model_params());
  std::thread other([&] { train_together(b, group.rank(1)); });
  train_together(a, group.rank(0));
  other.join();
  CHECK(a.model().model_params() == b.model().model_params());
  CHECK(a.model().policy_params() == b.model().policy_params());
  CHECK(a.learner().target_value_params() == b.learner().target_value_params());
  // Another seed still: the ranks' own streams stay their own.
  CHECK(a.rng()() != b.rng()());

  b.model().model_params()[3] += 1e-3f;
  std::string seen_a, seen_b;
  std::thread check([&] {
    try {
      check_same_weights(b, group.rank(1));
    } catch (const Error& e) {
      seen_b = e.what();
    }
  });
  try {
    check_same_weights(a, group.rank(0));
  } catch (const Error& e) {
    seen_a = e.what();
  }
  check.join();
  CHECK_THAT(seen_a, Catch::Contains("the weights of rank 0 differ from the other ranks'"));
  CHECK_THAT(seen_b, Catch::Contains("the weights of rank 1 differ"));
}
