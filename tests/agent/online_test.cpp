// Online learning (docs/online.md): the actor and the learner parts driven in lock-step
// are the synchronous Trainer to the byte; on threads they lose nothing the actor
// records, whether the learner is much slower or much faster than the actor; the
// queue and the weight exchange hand over whole records and whole snapshots; the actor
// acts on while the learner is stalled; a stop request ends a run within one control
// period. The cases tagged [threads] also run under ThreadSanitizer (online_tsan_tests).

#include <catch2/catch.hpp>

#include <atomic>
#include <filesystem>
#include <fstream>
#include <mutex>
#include <sstream>
#include <string>
#include <thread>

#include "bmpc/agent.hpp"
#include "bmpc/env/point_mass.hpp"
#include "bmpc/env/wrappers.hpp"
#include "support/light_agent.hpp"

using namespace bmpc;
namespace fs = std::filesystem;

namespace online_test {

std::string file_text(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

// A fixed-seed run of `recipe` by Trainer::run and by run_online in lock-step: metrics,
// configuration, checkpoint and policy files are the same bytes.
template <Recipe R>
void same_as_synchronous(const fs::path& root) {
  constexpr Dims D = recipe_dims(test::kLightDims, R);
  const AgentConfig config = apply_recipe(test::light_config(5), R);
  const long steps = 330;  // a seed phase of 120, reanalyses, evaluations, checkpoints, a partial last episode
  {
    Agent<D> agent(config, steps);
    PointMass env;
    Trainer trainer(agent, env, env, test::quiet_run(steps, root / "sync"));
    trainer.run();
  }
  {
    Agent<D> agent(config, steps);
    PointMass env;
    Trainer trainer(agent, env, env, test::quiet_run(steps, root / "lock_step"));
    trainer.run_online(OnlineConfig{}, OnlineMode::lock_step);
  }
  for (const char* file : {"metrics.csv", "checkpoint.bin", "policy.bin"}) {
    INFO(file);
    const std::string sync = file_text(root / "sync" / file);
    CHECK(!sync.empty());
    const bool same = sync == file_text(root / "lock_step" / file);
    CHECK(same);
  }
  // config.toml: the synchronous run's, then the online settings.
  const std::string sync = file_text(root / "sync" / "config.toml");
  const std::string online = file_text(root / "lock_step" / "config.toml");
  CHECK(online.starts_with(sync + "\n[online]\nupdate_ratio = 1.0\n"));
}

// A point mass whose steps take `delay` of wall time, like a robot's control period.
struct TimedPointMass : PointMass {
  std::chrono::microseconds delay{0};
  StepResult<4> step(const ActionVector<2>& a) {
    if (delay.count() > 0) std::this_thread::sleep_for(delay);
    return PointMass::step(a);
  }
};

// A robot at a 2 ms control period that counts the actions which begin after `stop`
// is set.
struct StoppedRobot {
  static constexpr int obs_dim = 4, action_dim = 2;
  RealTime<PointMass> robot{PointMass{}, std::chrono::milliseconds(2)};
  const std::atomic<bool>* stop = nullptr;
  long actions_after_stop = 0;
  Observation<4> reset(std::uint64_t seed) { return robot.reset(seed); }
  StepResult<4> step(const ActionVector<2>& a) {
    if (stop->load()) ++actions_after_stop;
    return robot.step(a);
  }
};

}  // namespace online_test

TEST_CASE("online in lock-step is the synchronous trainer to the byte (BMPC and TD-MPC2)", "[online]") {
  const fs::path root = fs::temp_directory_path() / ("bmpc_online_lock_step_" + std::to_string(::getpid()));
  fs::remove_all(root);
  SECTION("BMPC") { online_test::same_as_synchronous<Recipe::bmpc>(root / "bmpc"); }
  SECTION("TD-MPC2") { online_test::same_as_synchronous<Recipe::tdmpc2>(root / "tdmpc2"); }
  fs::remove_all(root);
}

TEST_CASE("the queue is bounded: a full one refuses the newest record and counts it", "[online]") {
  online::SpscQueue<int> queue(3);
  CHECK(queue.capacity() == 3);
  for (int i = 0; i < 3; ++i) CHECK(queue.try_push(i));
  CHECK_FALSE(queue.try_push(3));
  CHECK(queue.dropped() == 1);
  int x = -1;
  REQUIRE(queue.try_pop(x));
  CHECK(x == 0);
  CHECK(queue.try_push(4));  // room again; the order is kept
  for (int want : {1, 2, 4}) {
    REQUIRE(queue.try_pop(x));
    CHECK(x == want);
  }
  CHECK_FALSE(queue.try_pop(x));
  CHECK(queue.pushed() == 4);
  CHECK(queue.popped() == 4);
  CHECK_THROWS_AS(online::SpscQueue<int>(0), ConfigError);
}

TEST_CASE("the weight exchange hands over whole snapshots, the newest, while the learner writes", "[online][threads]") {
  using Model = Agent<test::kLightDims>::Model;
  Model learner(test::light_config().resolved(1000).model);
  learner.model_params().setConstant(0.0f);
  online::WeightExchange<Model> weights(learner);
  CHECK_FALSE(weights.acquire());  // nothing new yet
  // One thread publishes version v with every parameter equal to v; the reader must
  // never see a mix of two versions, nor a version older than one it saw.
  std::atomic<bool> done{false};
  std::thread writer([&] {
    for (int v = 1; v <= 2000; ++v) {
      learner.model_params().setConstant(static_cast<float>(v));
      for (int k = 0; k < Model::num_policies; ++k) learner.policy_params(k).setConstant(static_cast<float>(v));
      weights.publish(learner, v);
    }
    done = true;
  });
  std::int64_t seen = 0;
  long taken = 0, torn = 0, backwards = 0;
  while (!done.load() || weights.published_version() != seen) {
    if (!weights.acquire()) continue;
    ++taken;
    const Model& m = weights.current();
    const float v = static_cast<float>(weights.current_version());
    if (!(m.model_params().array() == v).all() || !(m.policy_params(0).array() == v).all()) ++torn;
    if (weights.current_version() < seen) ++backwards;
    seen = weights.current_version();
  }
  writer.join();
  CHECK(taken > 0);
  CHECK(torn == 0);
  CHECK(backwards == 0);
  CHECK(seen == 2000);  // the newest one is always reached
}

TEST_CASE("online on threads: nothing the actor records is lost, with a learner much slower or faster", "[online][threads]") {
  const fs::path root = fs::temp_directory_path() / ("bmpc_online_threads_" + std::to_string(::getpid()));
  fs::remove_all(root);
  // Slow: four updates owed per step, a step every 0.2 ms, a queue of 64 records, so
  // that the learner falls behind and the queue fills. Fast: an update every tenth step.
  const auto [ratio, delay_us, queue] = GENERATE(std::tuple{4.0, 200, 64L}, std::tuple{0.1, 2000, 4096L});
  INFO("update ratio " << ratio);
  constexpr long steps = 400;
  Agent<test::kLightDims> agent(test::light_config(), steps);
  online_test::TimedPointMass env;
  env.delay = std::chrono::microseconds(delay_us);
  TrainerConfig run = test::quiet_run(steps, root / "run");
  run.eval_episodes = 0;
  run.checkpoint_every = 0;
  Trainer trainer(agent, env, env, run);
  OnlineConfig online;
  online.update_ratio = ratio;
  online.queue_capacity = queue;
  const OnlineSummary sum = trainer.run_online(online, OnlineMode::threads);
  WARN("update ratio " << ratio << ": " << sum.dropped << " records dropped, " << sum.cut_episodes << " episodes cut, "
                       << sum.updates << " updates, " << sum.owed_updates << " owed, staleness " << sum.mean_staleness
                       << " (at most " << sum.max_staleness << ")");
  CHECK(trainer.state().step == steps);
  CHECK(sum.recorded == steps);
  CHECK(sum.received == sum.recorded - sum.dropped);
  CHECK(sum.snapshots > 0);
  CHECK(sum.held_actions == 0);
  // The final checkpoint holds every episode that ended: 8 of 50 steps, less any cut at
  // a gap the full queue left (then stored in parts: fewer records, more episodes).
  Agent<test::kLightDims> loaded(test::light_config(), steps);
  const RunState at = load_training_checkpoint(loaded, trainer.checkpoint_path());
  CHECK(at.step == steps);
  const auto& buffer = loaded.buffer();
  const long stored_steps = static_cast<long>(buffer.size() - buffer.num_episodes());
  CHECK(stored_steps + sum.dropped == steps);  // every step recorded is stored or counted as dropped
  CHECK(buffer.num_episodes() >= 8);
  // Updates: the pretraining, then `ratio` per training step, as far as the learner got.
  CHECK(loaded.total_updates() == sum.updates);
  // Every step counts, those the full queue refused too (the learner sees their numbers).
  CHECK(sum.updates + sum.owed_updates + sum.missed_updates == 120 + static_cast<long>(ratio * (steps - 121) + 1e-9));
  if (queue > steps) CHECK(sum.dropped == 0);  // a queue that cannot fill loses nothing
  fs::remove_all(root);
}

TEST_CASE("a stop request ends an online run within one control period, with a checkpoint that resumes", "[online][threads]") {
  const fs::path root = fs::temp_directory_path() / ("bmpc_online_stop_" + std::to_string(::getpid()));
  fs::remove_all(root);
  constexpr long steps = 3000;  // 6 s at 2 ms: the request comes long before
  std::atomic<bool> stop{false};
  RunState at;
  {
    Agent<test::kLightDims> agent(test::light_config(), steps);
    online_test::StoppedRobot env;
    env.stop = &stop;
    TrainerConfig run = test::quiet_run(steps, root);
    run.eval_episodes = 0;
    Trainer trainer(agent, env, env, run);
    StopFlag flag(stop);
    trainer.add_observer(flag);
    // The request comes from another thread at a moment of its own: after the seed
    // phase (120 steps, 0.24 s), at some point of a period and of an episode.
    std::jthread person([&] {
      std::this_thread::sleep_for(std::chrono::microseconds(600'000 + 137 * (::getpid() % 100)));
      stop = true;
    });
    const OnlineSummary sum = trainer.run_online(OnlineConfig{}, OnlineMode::threads);
    person.join();
    at = trainer.state();
    INFO("stopped at step " << at.step);
    CHECK(at.step < steps);
    CHECK(env.actions_after_stop <= 1);  // the action of the period the request came in, at most
    CHECK(sum.cut_episodes == 0);        // the stopped episode ends at its last step, stored whole
    CHECK(sum.dropped == 0);
  }
  // The checkpoint holds every step up to the stop; the run continues from it.
  Agent<test::kLightDims> resumed(test::light_config(), steps);
  PointMass env;
  TrainerConfig run = test::quiet_run(steps, root);
  run.eval_episodes = 0;
  run.stop_at = at.step + 1;  // one more episode
  Trainer trainer(resumed, env, env, run);
  trainer.resume(root / "checkpoint.bin");
  const auto& buffer = resumed.buffer();
  CHECK(static_cast<long>(buffer.size() - buffer.num_episodes()) == at.step);
  trainer.run_online(OnlineConfig{}, OnlineMode::lock_step);
  CHECK(trainer.state().step > at.step);
  CHECK(trainer.state().episode == at.episode + 1);
  fs::remove_all(root);
}

TEST_CASE("the actor acts on, without waiting, while the learner is stalled", "[online][threads]") {
  constexpr Dims D = test::kLightDims;
  Agent<D> agent(test::light_config(), 1000);
  online::TransitionQueue<D> queue(64);
  online::WeightExchange<Agent<D>::Model> weights(agent.model());
  ThreadPool actor_pool(1);
  Actor<D> actor(agent, weights, queue, actor_pool);
  OnlineLearner<D> learner(agent, queue, weights, OnlineConfig{});
  // The learner thread is held before its loop for as long as the actor acts.
  std::mutex stall;
  std::unique_lock hold(stall);
  std::jthread thread([&](std::stop_token stop) {
    const std::lock_guard stalled(stall);
    learner.run(stop);
  });
  // Should a check throw, the learner is let go before the thread is joined.
  struct LetGo {
    std::unique_lock<std::mutex>& hold;
    ~LetGo() {
      if (hold.owns_lock()) hold.unlock();
    }
  } let_go{hold};
  PointMass env;
  Observation<4> obs = env.reset(1);
  actor.begin_episode(obs, 0);
  constexpr long steps = 300;
  for (long step = 0; step < steps; ++step) {
    const auto& d = actor.act(obs, {.policy = ActingPolicy::planner, .first_step = step % 50 == 0});
    REQUIRE(d.action.allFinite());
    const StepResult<4> r = env.step(d.action);
    const bool last = (step + 1) % 50 == 0;
    actor.observe(r.observation, static_cast<float>(r.reward), false, last);
    obs = r.observation;
    if (last) {
      obs = env.reset(static_cast<std::uint64_t>(step));
      actor.begin_episode(obs, step + 1);
    }
  }
  CHECK(queue.dropped() == steps - 64);  // the full queue refused the rest, counted
  hold.unlock();                         // the learner goes on and takes what the queue kept
  thread.request_stop();                 // it takes every record left before it stops
  thread.join();
  learner.rethrow_failure();
  CHECK(learner.report_view().received.load() == 64);
  CHECK(actor.held_actions() == 0);
}

TEST_CASE("a run stopped during its pretraining resumes owing the rest of it", "[online]") {
  constexpr Dims D = test::kLightDims;
  const AgentConfig config = test::light_config();  // a seed phase of 120 steps
  Agent<D> agent(config, 1000);
  {
    // The seed phase's episodes, and no update yet: as a checkpoint written by a stop
    // before the learner had run any of the pretraining.
    PointMass env;
    TrainerConfig run = test::quiet_run(100);  // two whole episodes, inside the seed phase
    run.eval_episodes = 0;
    Trainer trainer(agent, env, env, run);
    trainer.run();
  }
  REQUIRE(agent.buffer().num_episodes() >= 2);
  REQUIRE(agent.total_updates() == 0);
  online::TransitionQueue<D> queue(16);
  online::WeightExchange<Agent<D>::Model> weights(agent.model());
  OnlineLearner<D> learner(agent, queue, weights, OnlineConfig{});
  // The resumed run's first record, past the seed phase.
  online::Transition<D> record;
  record.step = config.seed_steps + 30;
  record.episode = 7;
  record.obs.setZero();
  record.next.setZero();
  record.action.setZero();
  record.mean.setConstant(0.0f);
  record.std.setConstant(0.5f);
  REQUIRE(queue.try_push(record));
  CHECK(learner.process() == 1);
  CHECK(agent.total_updates() == config.seed_steps + 1);  // the whole pretraining, then the step's update
  CHECK(learner.report_view().pretraining_updates.load() == config.seed_steps);
}
