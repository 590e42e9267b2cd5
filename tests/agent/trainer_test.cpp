// The training loop's own duties: the episode length is a time limit, the run's
// configuration is written into its folder, the trainer takes its types from its
// arguments, the progress line is an observer whose rate is the recent one, and metrics
// keep their digits.

#include <catch2/catch.hpp>

#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>

#include "bmpc/agent.hpp"
#include "bmpc/env/point_mass.hpp"
#include "support/light_agent.hpp"

using namespace bmpc;
namespace fs = std::filesystem;

namespace {
// A point mass whose episodes never end by themselves.
struct Endless : PointMass {
  StepResult<4> step(const ActionVector<2>& a) {
    auto r = PointMass::step(a);
    r.truncated = false;
    return r;
  }
};
}  // namespace

TEST_CASE("the trainer ends episodes at the agent's episode length", "[trainer]") {
  AgentConfig config = test::light_config();
  config.episode_length = 40;
  Agent<test::kLightDims> agent(config, 400);
  Endless env;
  TrainerConfig run;
  run.total_steps = 400;
  run.eval_every = 200;
  run.eval_episodes = 1;
  Trainer trainer(agent, env, env, run);  // the types come from the arguments
  static_assert(std::is_same_v<decltype(trainer), Trainer<Endless, test::kLightDims>>);
  trainer.run();
  CHECK(trainer.state().step == 400);
  CHECK(trainer.state().episode == 10);
  for (const auto& span : agent.buffer().episodes()) CHECK(span.length == 41);  // reset record + 40 steps
  // Evaluation episodes end there too: the return is at most 40 (reward ≤ 1 per step).
  CHECK(trainer.last_eval(ActingPolicy::planner).mean <= 40.0);
  CHECK(trainer.last_eval(ActingPolicy::planner).episodes == 1);
}

TEST_CASE("a run writes its effective configuration into its folder", "[trainer]") {
  const fs::path dir = fs::temp_directory_path() / ("bmpc_trainer_config_" + std::to_string(::getpid()));
  fs::remove_all(dir);
  Agent<test::kLightDims> agent(test::light_config(), 100);
  PointMass env;
  TrainerConfig run;
  run.total_steps = 100;
  run.eval_episodes = 0;
  run.output_dir = dir;
  Trainer trainer(agent, env, env, run);
  trainer.run();
  REQUIRE(fs::exists(trainer.config_path()));
  std::ifstream in(trainer.config_path());
  const std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  CHECK(text == trainer.config_text());
  // It reads back to the same settings.
  const std::string agent_part = text.substr(text.find("[agent]\n") + 8, text.find("\n[trainer]") - text.find("[agent]\n") - 8);
  AgentConfig back;
  io::config_from_text(agent_part, back, "config.toml");
  CHECK(back == agent.config());
  fs::remove_all(dir);
}

TEST_CASE("the progress rate is the recent one, not the average since the start", "[trainer]") {
  RecentRate rate(60.0);
  CHECK(rate.rate() == 0.0);
  rate.add(0.0, 0);
  CHECK(rate.rate() == 0.0);  // no time has passed
  // A fast seed phase: 2500 steps in 5 s, then one step a second for five minutes.
  rate.add(5.0, 2500);
  CHECK(rate.rate() == Approx(500.0));
  for (int t = 6; t <= 305; ++t) rate.add(t, 2500 + (t - 5));
  CHECK(rate.rate() == Approx(1.0));  // the average since 0 would be 9.2 steps/s
  // Many samples within a second count as one; the latest step always counts.
  for (int i = 1; i <= 10; ++i) rate.add(305.0 + 0.05 * i, 2800 + i);
  CHECK(rate.rate() > 1.0);
}

TEST_CASE("a progress line is an observer: quiet without one, the run's position with one", "[trainer]") {
  // The light agent's seed phase is shorter than the run, so the line shows an ETA at the end.
  Agent<test::kLightDims> agent(test::light_config(), 300);
  PointMass env;
  TrainerConfig run;
  run.total_steps = 300;
  run.eval_every = 300;
  run.eval_episodes = 1;
  Trainer trainer(agent, env, env, run);
  std::FILE* out = std::tmpfile();
  REQUIRE(out != nullptr);
  ProgressLine progress(out, false, 1e9);  // not a terminal: the first step and the end
  trainer.add_observer(progress);
  trainer.run();
  std::rewind(out);
  std::string text;
  for (int c; (c = std::fgetc(out)) != EOF;) text.push_back(static_cast<char>(c));
  std::fclose(out);
  INFO(text);
  CHECK(text.rfind("step 1/300 (0.3%) | ", 0) == 0);  // printed from the first step
  CHECK(text.find("ETA ?") != std::string::npos);    // in the seed phase: no ETA
  const std::string last = text.substr(text.rfind("step "));
  CHECK(last.rfind("step 300/300 (100.0%) | ", 0) == 0);
  CHECK(last.find("episode 6 | train return ") != std::string::npos);
  CHECK(last.find(" | eval mpc ") != std::string::npos);
  CHECK(std::count(text.begin(), text.end(), '\n') == 2);
}

TEST_CASE("metrics values are written with shortest round-trip precision", "[trainer]") {
  CHECK(io::shortest_number(3e-7) == "3e-07");
  CHECK(io::shortest_number(0.1f) == "0.1");
  CHECK(io::shortest_number(1.0 / 3.0) == "0.3333333333333333");
  CHECK(io::shortest_number(878.625) == "878.625");
  // A run's losses keep their digits (six decimals would give at most six here).
  const fs::path dir = fs::temp_directory_path() / ("bmpc_trainer_digits_" + std::to_string(::getpid()));
  fs::remove_all(dir);
  Agent<test::kLightDims> agent(test::light_config(), 200);
  PointMass env;
  TrainerConfig run;
  run.total_steps = 200;
  run.eval_episodes = 0;
  run.output_dir = dir;
  Trainer trainer(agent, env, env, run);
  trainer.run();
  std::ifstream in(trainer.metrics_path());
  std::string header, row;
  std::getline(in, header);
  while (std::getline(in, row) && row.rfind("train,200,", 0) != 0) {
  }
  REQUIRE(row.rfind("train,200,", 0) == 0);
  // consistency_loss is the ninth column.
  std::string field;
  std::istringstream cells(row);
  for (int i = 0; i < 9; ++i) std::getline(cells, field, ',');
  const double value = std::stod(field);
  CHECK(field == io::shortest_number(value));
  CHECK(field.size() > 8);
  fs::remove_all(dir);
}

namespace {
// Records every report, checks their order, and asks to stop after `stop_after` episodes.
struct Recorder : TrainerObserver {
  long run_begin = 0, run_end = 0, steps = 0, updates = 0, pretraining_steps_seen = 0, episodes = 0, evaluations = 0,
       checkpoints = 0, eval_steps = 0, eval_episodes_ended = 0;
  long stop_after = -1;
  std::vector<double> returns;
  std::vector<long> eval_episode_lengths;
  long last_step = 0;  // on_step reports the step count after the step
  void on_run_begin(const RunInfo&) override { ++run_begin; }
  void on_step(const RunInfo& r) override {
    CHECK(r.state.step == last_step + 1);  // every step, in order
    last_step = r.state.step;
    ++steps;
  }
  void on_update(const RunInfo&, const UpdateInfo<float>&) override { ++updates; }
  void on_episode_end(const RunInfo&, const EpisodeReport& e) override {
    CHECK(e.dropped == nullptr);
    returns.push_back(e.episode_return);
    ++episodes;
  }
  void on_eval_step(const RunInfo&, const EvalStep& s) override {
    if (s.step == 0) CHECK(eval_steps_in_episode == 0);
    ++eval_steps;
    ++eval_steps_in_episode;
    if (s.last) {
      eval_episode_lengths.push_back(s.step);
      CHECK(eval_steps_in_episode == s.step + 1);  // the reset and every step
      eval_steps_in_episode = 0;
      ++eval_episodes_ended;
    }
  }
  void on_evaluation(const RunInfo&, const EvalReport& e) override {
    CHECK(e.network != nullptr);
    ++evaluations;
  }
  void on_checkpoint(const RunInfo&, const fs::path& path) override {
    CHECK(fs::exists(path));
    ++checkpoints;
  }
  void on_run_end(const RunInfo&) override { ++run_end; }
  bool should_stop(const RunInfo& r) override { return stop_after >= 0 && r.state.episode >= stop_after; }
  long eval_steps_in_episode = 0;
};
}  // namespace

TEST_CASE("observers see every step, update, episode, evaluation and checkpoint, and can stop a run", "[trainer]") {
  const fs::path dir = fs::temp_directory_path() / ("bmpc_trainer_observers_" + std::to_string(::getpid()));
  fs::remove_all(dir);
  AgentConfig config = test::light_config();
  config.episode_length = 50;
  config.seed_steps = 100;
  Agent<test::kLightDims> agent(config, 300);
  Endless env;
  TrainerConfig run;
  run.total_steps = 300;
  run.eval_every = 150;
  run.eval_episodes = 2;
  run.checkpoint_every = 100;
  run.output_dir = dir;
  Trainer trainer(agent, env, env, run);
  Recorder seen;
  trainer.add_observer(seen);
  trainer.run();
  CHECK(seen.run_begin == 1);
  CHECK(seen.run_end == 1);
  CHECK(seen.steps == 300);
  // 100 pretraining updates at the seed phase's last step, then one per later step.
  CHECK(seen.updates == 100 + 199);
  CHECK(seen.returns == trainer.train_returns());
  CHECK(seen.episodes == 6);
  CHECK(seen.evaluations == 3);  // at 0, 150 and 300
  CHECK(seen.eval_episodes_ended == 3 * 2 * 2);  // both policies
  for (long length : seen.eval_episode_lengths) CHECK(length == 50);
  CHECK(seen.checkpoints == 3);  // at 100, 200 and the final one

  // An observer stops a run at an episode end, with a checkpoint a resume continues from.
  fs::remove_all(dir);
  Agent<test::kLightDims> agent2(config, 300);
  Trainer stopped(agent2, env, env, run);
  Recorder stopper;
  stopper.stop_after = 3;
  stopped.add_observer(stopper);
  stopped.run();
  CHECK(stopped.state().step == 150);
  CHECK(stopper.run_end == 1);
  CHECK(fs::exists(stopped.checkpoint_path()));
  fs::remove_all(dir);
}
