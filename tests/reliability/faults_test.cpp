// Faults the agent recovers from (non-finite observations, rewards and weights) and
// faults it reports clearly without losing data (a full disk, an unwritable folder,
// inconsistent checkpoint contents, interrupted metrics).

#include <catch2/catch.hpp>

#include <csignal>
#include <limits>
#include <set>
#include <sys/resource.h>
#include <sys/wait.h>

#include "reliability/support.hpp"

using namespace bmpc;
using namespace reliability;
namespace fs = std::filesystem;
using Catch::Matchers::Contains;

namespace {
constexpr float kNaN = std::numeric_limits<float>::quiet_NaN();

// Point mass that returns a non-finite observation or reward on given episodes (counted
// over resets), at a given step of the episode (0: at the reset itself).
struct Glitchy : PointMass {
  std::set<int> bad_episodes;
  int bad_step = 10;
  bool bad_reward = false;
  int episode = -1, steps = 0;
  Observation<4> reset(std::uint64_t seed) {
    ++episode;
    steps = 0;
    auto obs = PointMass::reset(seed);
    if (bad_step == 0 && bad_episodes.count(episode) != 0) obs(2) = kNaN;
    return obs;
  }
  StepResult<4> step(const ActionVector<2>& a) {
    auto r = PointMass::step(a);
    if (++steps == bad_step && bad_episodes.count(episode) != 0) {
      if (bad_reward) r.reward = -std::numeric_limits<double>::infinity();
      else r.observation(0) = kNaN;
    }
    return r;
  }
};

bool buffer_finite(Agent<kDims>& agent) {
  return agent.buffer().invalid_records() == nullptr;
}

// The value of column `name` in the last row of a metrics.csv text.
std::string last_value(const std::string& csv, const std::string& name) {
  auto split = [](const std::string& line) {
    std::vector<std::string> out(1);
    for (char c : line) {
      if (c == ',') out.emplace_back();
      else out.back().push_back(c);
    }
    return out;
  };
  const auto header = split(csv.substr(0, csv.find('\n')));
  const std::size_t end = csv.find_last_of('\n', csv.size() - 2);
  const auto row = split(csv.substr(end + 1, csv.size() - end - 2));
  const auto at = std::find(header.begin(), header.end(), name) - header.begin();
  return static_cast<std::size_t>(at) < row.size() ? row[static_cast<std::size_t>(at)] : "?";
}
}  // namespace

TEST_CASE("non-finite observations and rewards drop their episode and are counted", "[reliability]") {
  const int bad_step = GENERATE(0, 10);
  const bool bad_reward = bad_step != 0 && GENERATE(false, true);
  Agent<kDims> agent(light_config(), 400);
  Glitchy env, eval_env;
  env.bad_episodes = {1, 4, 5};  // 4 and 5 in a row, below the limit of 3
  env.bad_step = bad_step;
  env.bad_reward = bad_reward;
  eval_env.bad_episodes = {0};  // the first evaluation episode
  eval_env.bad_step = 5;
  const fs::path dir = temp_dir("nonfinite");
  TrainerConfig run = quiet_run(400, dir);
  Trainer trainer(agent, env, eval_env, run);
  trainer.run();
  // Three training episodes and one evaluation episode dropped; the dropped training
  // steps still count, so the run ends at the first whole-episode end at or after 400.
  CHECK(trainer.state().dropped_episodes == 4);
  CHECK(trainer.state().step == (bad_step == 0 ? 400 : 430));
  CHECK(trainer.train_returns().size() == 8);
  CHECK(agent.buffer().episodes_added() == 8);
  CHECK(buffer_finite(agent));
  const std::string csv = read_text(dir / "metrics.csv");
  // Header, train, dropped and evaluation rows (at steps 0, 200 and 400).
  CHECK(std::count(csv.begin(), csv.end(), '\n') == 1 + 8 + 3 + 3);
  CHECK(last_value(csv, "dropped_episodes") == "4");
  // The evaluation averaged the other episode only.
  CHECK(trainer.last_eval(ActingPolicy::planner).episodes == 2);
  fs::remove_all(dir);
}

TEST_CASE("too many dropped episodes in a row stop the run with a clear error", "[reliability]") {
  Agent<kDims> agent(light_config(), 600);
  Glitchy env;
  env.bad_episodes = {2, 3, 4};
  TrainerConfig run = quiet_run(600);
  run.eval_episodes = 0;
  Trainer trainer(agent, env, env, run);
  try {
    trainer.run();
    FAIL("no error");
  } catch (const NumericError& e) {
    // Two whole episodes (steps 0-99), then three that fail at their 10th step.
    CHECK_THAT(e.what(), Contains("non-finite observation at step 129 (training), 3 episodes in a row"));
  }
  CHECK(trainer.state().dropped_episodes == 3);
}

namespace {
// The checkpoint of one 300-step run (6 episodes stored), trained once per process and
// loaded by every section: a run each would take minutes under the sanitizers.
struct TrainedCheckpoint {
  fs::path dir = temp_dir("faults_trained");
  TrainedCheckpoint() {
    Agent<kDims> agent(light_config(), 1000);
    PointMass env;
    TrainerConfig run = quiet_run(300);
    run.eval_episodes = 0;
    Trainer trainer(agent, env, env, run);
    trainer.run();
    save_training_checkpoint(agent, run, trainer.state(), dir / "c.bin");
  }
  ~TrainedCheckpoint() { fs::remove_all(dir); }
};

const fs::path& trained_checkpoint() {
  static const TrainedCheckpoint trained;
  static const fs::path path = trained.dir / "c.bin";
  return path;
}
}  // namespace

TEST_CASE("non-finite weights are restored from the last good state and counted", "[reliability]") {
  Agent<kDims> agent(light_config(), 1000);
  load_training_checkpoint(agent, trained_checkpoint());  // loading keeps the good state
  auto& m = agent.model();
  auto& learner = agent.learner();
  const nn::Arena<float> good_model = m.model_params(), good_policy = m.policy_params();
  const nn::Arena<float> good_target = learner.target_value_params();
  const Observation<4> obs = PointMass{}.reset(3);

  SECTION("in the model: the update is skipped and the weights restored") {
    m.model_params()(17) = kNaN;
    const long skipped = agent.skipped_updates();
    const auto info = agent.update();
    CHECK(info.skipped);
    CHECK(agent.skipped_updates() == skipped + 1);
    CHECK(agent.restored_weights() == 1);
    CHECK(m.model_params() == good_model);
    CHECK_FALSE(agent.update().skipped);
  }
  SECTION("in the policy: acting restores them and still returns a finite action") {
    m.policy_params()(3) = std::numeric_limits<float>::infinity();
    CHECK(agent.act(obs, {.policy = ActingPolicy::network, .first_step = true, .noise = Noise::none}).action.allFinite());
    CHECK(agent.restored_weights() == 1);
    CHECK(m.policy_params() == good_policy);
    // The planner may still find a finite action (its prior samples score 0, the others
    // not); the next update finds the weights then.
    m.policy_params()(5) = kNaN;
    CHECK(agent.act(obs, {.policy = ActingPolicy::planner, .first_step = true}).action.allFinite());
    agent.update();
    CHECK(agent.restored_weights() == 2);
    CHECK(agent.weights_finite());
  }
  SECTION("in the model, mid-episode: the planner's next action is from the restored weights") {
    CHECK(agent.act(obs, {.policy = ActingPolicy::planner, .first_step = true}).action.allFinite());  // sets the warm start
    m.model_params().head(64).setConstant(kNaN);
    CHECK(agent.act(obs, {.policy = ActingPolicy::planner}).action.allFinite());
    CHECK(agent.restored_weights() == 1);
    CHECK(m.model_params() == good_model);
  }
  SECTION("in the value target and the optimiser: found by the next update") {
    const bool target = GENERATE(true, false);
    if (target) learner.target_value_params()(0) = kNaN;
    else learner.rest_adam().exp_avg_sq(0) = kNaN;
    // A non-finite target fails the TD targets at once; a non-finite moment turns its
    // parameter non-finite in the first step, and that fails the next update.
    agent.update();
    agent.update();
    CHECK(agent.restored_weights() == 1);
    CHECK(learner.target_value_params().allFinite());
    CHECK(learner.rest_adam().exp_avg_sq.allFinite());
    CHECK(agent.weights_finite());
  }
  SECTION("the counter is saved in checkpoints") {
    m.model_params()(0) = kNaN;
    agent.update();
    const fs::path dir = temp_dir("restored");
    save_training_checkpoint(agent, TrainerConfig{}, RunState{300, 6, 0, 0, 2}, dir / "c.bin");
    Agent<kDims> other(light_config(), 1000);
    const RunState back = load_training_checkpoint(other, dir / "c.bin");
    CHECK(back.dropped_episodes == 2);
    CHECK(other.restored_weights() == 1);
    fs::remove_all(dir);
  }
  CHECK(good_target.allFinite());
}

namespace {
// Point mass that corrupts the agent's weights at one step of a run, as a bit flip would.
struct Corrupting : PointMass {
  Agent<kDims>* agent = nullptr;
  long at = 0, steps = 0;
  StepResult<4> step(const ActionVector<2>& a) {
    if (++steps == at) agent->model().model_params()(42) = kNaN;
    return PointMass::step(a);
  }
};
}  // namespace

TEST_CASE("a run recovers from weights corrupted mid-run", "[reliability]") {
  Agent<kDims> agent(light_config(), 400);
  Corrupting env;
  env.agent = &agent;
  env.at = 4 * 50 + 160;  // after the first evaluation's 2 + 2 episodes: training step 160
  const fs::path dir = temp_dir("corrupting");
  Trainer trainer(agent, env, env, quiet_run(400, dir));
  trainer.run();
  CHECK(agent.restored_weights() == 1);
  CHECK(agent.weights_finite());
  const std::string csv = read_text(dir / "metrics.csv");
  CHECK(last_value(csv, "restored_weights") == "1");
  CHECK(last_value(csv, "skipped_updates") == "1");
  CHECK(std::isfinite(trainer.last_eval(ActingPolicy::planner).mean));
  fs::remove_all(dir);
}

namespace {
// Runs `body` in a child process whose files may not grow beyond `limit` bytes (what a
// full disk does to a write), and returns the child's exit code.
template <typename F>
int with_file_size_limit(rlim_t limit, F body) {
  const pid_t pid = ::fork();
  if (pid == 0) {
    std::signal(SIGXFSZ, SIG_IGN);  // a failed write instead of a signal
    const rlimit r{limit, limit};
    ::setrlimit(RLIMIT_FSIZE, &r);
    int code = 0;
    try {
      code = body();
    } catch (...) {
      code = 99;
    }
    ::_exit(code);
  }
  int status = 0;
  ::waitpid(pid, &status, 0);
  return WIFEXITED(status) ? WEXITSTATUS(status) : 100;
}
}  // namespace

TEST_CASE("a full disk is a clear error and leaves the previous checkpoint intact", "[reliability]") {
  const fs::path dir = temp_dir("full_disk");
  Agent<kDims> agent(light_config(), 600);
  PointMass env;
  TrainerConfig run = quiet_run(200, dir);
  Trainer trainer(agent, env, env, run);
  trainer.run();
  const std::string saved = read_text(dir / "checkpoint.bin");
  REQUIRE(saved.size() > 10'000);

  // A save that runs out of space: Error saying so, the old file unchanged, no temporary.
  const int save = with_file_size_limit(saved.size() / 2, [&] {
    try {
      save_training_checkpoint(agent, TrainerConfig{}, RunState{}, dir / "checkpoint.bin");
    } catch (const Error& e) {
      return std::string(e.what()).find("failed (disk full?)") != std::string::npos ? 0 : 2;
    }
    return 1;
  });
  CHECK(save == 0);
  CHECK(read_text(dir / "checkpoint.bin") == saved);
  CHECK_FALSE(fs::exists(dir / "checkpoint.bin.tmp"));
  Agent<kDims> other(light_config(), 600);
  CHECK(load_training_checkpoint(other, dir / "checkpoint.bin").step == 200);

  // A training run whose metrics can no longer grow stops with a clear error (the
  // limit holds the run's config.toml, written first, but not 20 episodes of metrics).
  const fs::path dir2 = temp_dir("full_disk_metrics");
  const int metrics = with_file_size_limit(2500, [&] {
    Agent<kDims> a(light_config(), 1000);
    PointMass e;
    TrainerConfig r = quiet_run(1000, dir2);
    r.checkpoint_every = 0;  // the metrics fill the space first
    Trainer t(a, e, e, r);
    try {
      t.run();
    } catch (const Error& err) {
      return std::string(err.what()).find("metrics.csv failed (disk full?)") != std::string::npos ? 0 : 2;
    }
    return 1;
  });
  CHECK(metrics == 0);
  fs::remove_all(dir);
  fs::remove_all(dir2);
}

TEST_CASE("an output folder that cannot be created or written is a clear error", "[reliability]") {
  const fs::path dir = temp_dir("unwritable");
  std::ofstream(dir / "file") << "not a folder";
  Agent<kDims> agent(light_config(), 200);
  PointMass env;
  Trainer trainer(agent, env, env, quiet_run(200, dir / "file" / "run"));
  CHECK_THROWS_WITH(trainer.run(), Contains("cannot create the output folder") && Contains("file/run"));
  CHECK_THROWS_WITH(save_checkpoint(agent, dir / "file" / "c.bin"), Contains("cannot open") && Contains("c.bin.tmp"));
  fs::remove_all(dir);
}

namespace {
// A valid checkpoint's bytes, with one int64 of section `name` replaced and the checksum
// recomputed, so that only the loader's consistency checks can reject it.
std::vector<char> with_value(std::vector<char> bytes, const std::string& name, std::size_t index, std::int64_t v) {
  // Magic, version, byte order, kind, scalar size, size count, sizes, payload length.
  const std::size_t payload_at = 8 + 4 + 4 + 4 + 4 + 4 + 4 * Dims::field_count + 8;
  std::size_t p = payload_at;
  for (;;) {
    std::uint32_t len = 0;
    std::memcpy(&len, bytes.data() + p, 4);
    const std::string section(bytes.data() + p + 4, len);
    std::uint64_t size = 0;
    std::memcpy(&size, bytes.data() + p + 4 + len, 8);
    if (section == name) {
      std::memcpy(bytes.data() + p + 4 + len + 8 + index * 8, &v, 8);
      break;
    }
    p += 4 + len + 8 + size;
  }
  const std::string_view payload(bytes.data() + payload_at, bytes.size() - payload_at - 8);
  const std::uint64_t sum = io::fnv1a(payload);
  std::memcpy(bytes.data() + bytes.size() - 8, &sum, 8);
  return bytes;
}
}  // namespace

TEST_CASE("a checkpoint with a valid checksum but inconsistent contents is rejected", "[reliability]") {
  const fs::path dir = temp_dir("inconsistent");
  Agent<kDims> agent(light_config(), 600);
  PointMass env;
  Trainer trainer(agent, env, env, quiet_run(200, dir));
  trainer.run();
  const std::string text = read_text(dir / "checkpoint.bin");
  const std::vector<char> bytes(text.begin(), text.end());
  struct Case {
    const char* section;
    std::size_t index;
    std::int64_t value;
    const char* message;
  };
  const Case cases[] = {
      {"buffer.state", 0, std::int64_t{1} << 61, "replay buffer capacity is invalid"},
      {"buffer.state", 1, -1, "the head is outside the ring"},
      {"buffer.state", 2, 7, "the record count differs"},
      {"buffer.state", 4, 5, "not contiguous"},
      {"buffer.state", 5, 1, "lengths do not fit"},
      {"buffer.state", 6, 9, "ids are not increasing"},
      {"agent.counters", 1, -4, "section 'agent.counters' is invalid: a count is negative"},
      {"trainer.step", 0, -1, "section 'trainer.step' is invalid: a count is negative"},
      {"agent.rng", 0, 0, "all zero"},
      {"agent.counters", 4, -1, "section 'agent.counters' is invalid: a count is negative"},
      {"planner.has_warm_start", 0, 2, "a flag is neither 0 nor 1"},
      {"learner.adam.rest.step", 0, std::int64_t{1} << 60, "a count is negative or out of range"},
  };
  Agent<kDims> target(light_config(), 600);
  const nn::Arena<float> before = target.model().model_params();
  for (const Case& c : cases) {
    INFO(c.section << "[" << c.index << "] = " << c.value);
    auto bad = with_value(bytes, c.section, c.index, c.value);
    if (std::string(c.section) == "agent.rng") {
      for (std::size_t i = 1; i < 4; ++i) bad = with_value(bad, c.section, i, 0);
    }
    const fs::path crafted = dir / "crafted.bin";
    std::ofstream(crafted, std::ios::binary).write(bad.data(), static_cast<std::streamsize>(bad.size()));
    CHECK_THROWS_WITH(load_training_checkpoint(target, crafted), Contains("crafted.bin: ") && Contains(c.message));
    CHECK(target.model().model_params() == before);
    CHECK(target.buffer().size() == 0);
  }
  fs::remove_all(dir);
}

TEST_CASE("resuming keeps exactly the metrics bytes written before the checkpoint", "[reliability]") {
  const std::string header = metrics_header() + "\n";
  const std::string rows = "eval,0,0,,1,0,1,0\ntrain,50,1,3\ntrain,100,2,4\n";
  const auto size = [](const std::string& s) { return static_cast<std::int64_t>(s.size()); };
  // The checkpoint after the train row of step 100 recorded the file's size then.
  CHECK(metrics_prefix(header + rows + "eval,100,2,,2", size(header + rows), "m") == header + rows);
  CHECK(metrics_prefix(header + rows, size(header + rows), "m") == header + rows);
  CHECK(metrics_prefix(header, size(header), "m") == header);
  CHECK_THROWS_WITH(metrics_prefix("kind,step\ntrain,1\n", 10, "old.csv"),
                    Contains("old.csv: its columns are not this version's"));
  // Shorter than recorded (not this run's file), or a size that cuts a line.
  CHECK_THROWS_WITH(metrics_prefix(header + rows, size(header + rows) + 1, "m.csv"),
                    Contains("m.csv: it does not match the checkpoint"));
  CHECK_THROWS_WITH(metrics_prefix(header + rows, size(header) + 3, "m.csv"), Contains("m.csv: it does not match"));
  CHECK_THROWS_WITH(metrics_prefix(header + rows, 0, "m.csv"), Contains("m.csv: it does not match"));
}

namespace {
// A point mass that raises a stop request after a given number of steps, as a signal
// handler would at any moment.
struct StopsAfter : PointMass {
  std::atomic<bool>* stop = nullptr;
  long steps_left = -1;  // never
  StepResult<4> step(const ActionVector<2>& a) {
    if (--steps_left == 0) stop->store(true);
    return PointMass::step(a);
  }
};
}  // namespace

TEST_CASE("a stop request ends the run at the episode end with a checkpoint, and resuming finishes it exactly",
          "[reliability]") {
  const fs::path dir = temp_dir("stop_request");
  {
    Agent<kDims> agent(light_config(), 200);
    PointMass train_env, eval_env;
    Trainer trainer(agent, train_env, eval_env, quiet_run(200, dir / "whole"));
    trainer.run();
  }
  std::atomic<bool> stop{false};
  {
    Agent<kDims> agent(light_config(), 200);
    StopsAfter train_env, eval_env;
    train_env.stop = &stop;
    train_env.steps_left = 130;  // inside the third episode (50 steps each), between checkpoints
    TrainerConfig run = quiet_run(200, dir / "stopped");
    Trainer trainer(agent, train_env, eval_env, run);
    StopFlag stop_flag(stop);
    trainer.add_observer(stop_flag);
    trainer.run();
    CHECK(trainer.state().step == 150);
    CHECK(load_training_checkpoint(agent, trainer.checkpoint_path()).step == 150);
  }
  {
    stop = false;
    Agent<kDims> agent(light_config(), 200);
    PointMass train_env, eval_env;
    TrainerConfig run = quiet_run(200, dir / "stopped");
    Trainer trainer(agent, train_env, eval_env, run);
    StopFlag stop_flag(stop);
    trainer.add_observer(stop_flag);
    trainer.resume(trainer.checkpoint_path());
    trainer.run();
    CHECK(trainer.state().step == 200);
  }
  CHECK(read_text(dir / "stopped" / "metrics.csv") == read_text(dir / "whole" / "metrics.csv"));
  const bool same_checkpoint =
      read_text(dir / "stopped" / "checkpoint.bin") == read_text(dir / "whole" / "checkpoint.bin");
  CHECK(same_checkpoint);

  // A request during an evaluation (the first, at step 0) stops the run after it,
  // before another episode starts; resuming does not evaluate again.
  stop = false;
  {
    Agent<kDims> agent(light_config(), 200);
    StopsAfter train_env, eval_env;
    eval_env.stop = &stop;
    eval_env.steps_left = 10;
    TrainerConfig run = quiet_run(200, dir / "stopped_in_eval");
    Trainer trainer(agent, train_env, eval_env, run);
    StopFlag stop_flag(stop);
    trainer.add_observer(stop_flag);
    trainer.run();
    CHECK(trainer.state().step == 0);
    CHECK(trainer.state().evaluations == 1);
  }
  {
    stop = false;
    Agent<kDims> agent(light_config(), 200);
    PointMass train_env, eval_env;
    Trainer trainer(agent, train_env, eval_env, quiet_run(200, dir / "stopped_in_eval"));
    trainer.resume(trainer.checkpoint_path());
    trainer.run();
  }
  CHECK(read_text(dir / "stopped_in_eval" / "metrics.csv") == read_text(dir / "whole" / "metrics.csv"));
  const bool same_after_eval_stop =
      read_text(dir / "stopped_in_eval" / "checkpoint.bin") == read_text(dir / "whole" / "checkpoint.bin");
  CHECK(same_after_eval_stop);
  fs::remove_all(dir);
}
