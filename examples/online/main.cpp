// Learns the point mass as on a robot (docs/online.md): the environment runs in
// wall-clock time at a fixed control period (bmpc::RealTime), an actor acts and records
// on this thread, and a learner thread updates beside it; neither waits for the other.
// Ctrl-C ends the control loop at the step in progress and leaves a checkpoint that
// --resume continues (a second Ctrl-C ends the process at once). The model has the point-mass example's sizes, so bmpc_deploy runs its
// policy.bin.
//
//   bmpc_online [--steps N] [--period-ms P] [--update-ratio R] [--seed S] [--out DIR] [--resume FILE]

#include "command_line.hpp"
#include <bmpc/bmpc.hpp>

#include <atomic>
#include <chrono>
#include <csignal>
#include <cstdint>
#include <ctime>
#include <cstdio>
#include <exception>
#include <string>
#include <unistd.h>

#include "point_mass/dims.hpp"

namespace {

// Nanoseconds of the monotonic clock: clock_gettime is async-signal-safe, so the
// signal handler can take the time of the request.
std::int64_t monotonic_ns() {
  timespec t{};
  ::clock_gettime(CLOCK_MONOTONIC, &t);
  return static_cast<std::int64_t>(t.tv_sec) * 1'000'000'000 + t.tv_nsec;
}

// Set by the signal handler (lock-free atomics are safe there).
std::atomic<bool> stop_requested{false};
std::atomic<std::int64_t> requested_at{0};
static_assert(std::atomic<bool>::is_always_lock_free && std::atomic<std::int64_t>::is_always_lock_free);

void on_signal(int) {
  std::int64_t none = 0;  // the first request's time is kept
  requested_at.compare_exchange_strong(none, monotonic_ns());
  stop_requested.store(true);
}

// SIGINT and SIGTERM stop the run with a checkpoint; a second one ends the process at
// once (the handler is reset after the first).
void stop_on_signals() {
  struct sigaction action {};
  action.sa_handler = on_signal;
  action.sa_flags = SA_RESETHAND;
  sigemptyset(&action.sa_mask);
  ::sigaction(SIGINT, &action, nullptr);
  ::sigaction(SIGTERM, &action, nullptr);
}

// When the last training episode ended: after a stop request, the end of the control loop.
struct EpisodeClock : bmpc::TrainerObserver {
  std::int64_t last_end = 0;
  void on_episode_end(const bmpc::RunInfo&, const bmpc::EpisodeReport&) override { last_end = monotonic_ns(); }
};

struct Options {
  long steps = 3000, seed = 1;
  double period_ms = 10.0;
  bmpc::OnlineConfig online;  // update ratio 1, a snapshot after every update
  std::string out = "out/online", resume;
};

int train(const Options& o) {
  bmpc::AgentConfig config;
  config.episode_length = 50;
  config.seed_steps = 500;
  config.seed = static_cast<std::uint64_t>(o.seed);
  bmpc::ThreadPool learner_pool(1);  // the learner's core; the actor plans on a thread of its own
  bmpc::Agent<examples::point_mass_dims> agent(config, o.steps, learner_pool);

  // The "robot": one step per control period of wall time, the previous action held
  // when a new one is late. Evaluation runs on an unpaced copy.
  using Robot = bmpc::RealTime<bmpc::PointMass>;
  const auto period = std::chrono::nanoseconds(static_cast<long long>(o.period_ms * 1e6));
  Robot robot(bmpc::PointMass{}, period), eval_env(bmpc::PointMass{}, std::chrono::nanoseconds(0));
  bmpc::TrainerConfig run;
  run.total_steps = o.steps;
  run.eval_every = 1000;
  run.eval_episodes = 5;
  run.checkpoint_every = 1000;  // written by the learner thread while the actor acts
  run.output_dir = o.out;
  run.env_seed = static_cast<std::uint64_t>(o.seed) * 100000;
  bmpc::Trainer trainer(agent, robot, eval_env, run);
  if (!o.resume.empty()) trainer.resume(o.resume);
  bmpc::ProgressLine progress(stdout, isatty(fileno(stdout)) != 0, 5.0);
  trainer.add_observer(progress);
  bmpc::StopFlag stop(stop_requested);
  trainer.add_observer(stop);
  EpisodeClock episodes;
  trainer.add_observer(episodes);
  stop_on_signals();

  std::printf("BMPC on the point mass in real time: a %.1f ms control period, %ld steps, update ratio %.2f\n",
              o.period_ms, o.steps, o.online.update_ratio);
  std::fflush(stdout);
  const bmpc::OnlineSummary s = trainer.run_online(o.online, bmpc::OnlineMode::threads);
  const std::int64_t returned = monotonic_ns();
  const bmpc::DurationHistogram& loop = robot.loop_periods();
  std::printf("control loop: period p50 %.2f ms, p99 %.2f ms, max %.2f ms; %ld late actions of %ld steps\n",
              1e3 * loop.quantile(0.5), 1e3 * loop.quantile(0.99), 1e3 * loop.max(), robot.late_actions(), s.recorded);
  std::printf("learner: %ld updates, %.1f per second, update-to-data ratio %.2f after the seed phase (%ld owed, "
              "%ld missed); the actor's weights %.1f updates stale on average; %ld records dropped\n",
              s.updates, s.updates_per_second(), s.update_to_data(), s.owed_updates, s.missed_updates,
              s.mean_staleness, s.dropped);
  if (trainer.state().step < o.steps) {
    const std::int64_t request = requested_at.load();
    const auto ms = [&](std::int64_t t) { return 1e-6 * static_cast<double>(t - request); };
    if (episodes.last_end >= request) {
      std::printf("stopped at step %lld: the control loop ended %.1f ms after the request",
                  static_cast<long long>(trainer.state().step), ms(episodes.last_end));
    } else {  // the request came during an evaluation or between two episodes
      std::printf("stopped at step %lld, between two training episodes", static_cast<long long>(trainer.state().step));
    }
    std::printf(", the checkpoint was written %.1f ms after it; continue with --resume %s\n", ms(returned),
                trainer.checkpoint_path().c_str());
  } else {
    std::printf("final evaluation: MPC policy %.1f, network policy %.1f\n",
                trainer.last_eval(bmpc::ActingPolicy::planner).mean, trainer.last_eval(bmpc::ActingPolicy::network).mean);
  }
  std::printf("checkpoint: %s\npolicy: %s\n", trainer.checkpoint_path().c_str(), trainer.policy_path().c_str());
  return 0;
}

}  // namespace

int main(int argc, char** argv) try {
  Options o;
  CLI::App app{"Learns the point mass online, as on a robot: an actor in real time and a learner thread."};
  app.add_option("--steps", o.steps, "agent steps")->capture_default_str()->check(CLI::Range(1L, 1L << 40));
  app.add_option("--period-ms", o.period_ms, "the control period in wall-clock time")->capture_default_str()
      ->check(CLI::Range(0.1, 10000.0));
  app.add_option("--update-ratio", o.online.update_ratio, "updates per step after the seed phase")->capture_default_str()
      ->check(CLI::Range(1e-3, 1000.0));
  app.add_option("--seed", o.seed, "seed of the agent and the environment")->capture_default_str()
      ->check(CLI::Range(0L, 1L << 40));
  app.add_option("--out", o.out, "output folder")->capture_default_str();
  app.add_option("--resume", o.resume, "continue from this checkpoint")->check(CLI::ExistingFile);
  if (const int code = examples::parse_command_line(app, argc, argv); code >= 0) return code;
  return train(o);
} catch (const std::exception& e) {
  std::fprintf(stderr, "error: %s\n", e.what());
  return examples::kExitError;
}
