// Runs a trained agent in a fixed-rate control loop on the point-mass task and reports
// per-step latency (median, p99, max) of (a) the network policy alone and (b) the MPC
// planner, and whether each rate is met. Nothing inside the loops allocates.
//
//   bmpc_deploy [--preset point_mass|small|1m] [--checkpoint FILE] [--threads T]
//               [--policy-steps N] [--policy-rate HZ] [--planner-steps N] [--planner-rate HZ]
//
// Without --checkpoint the agent keeps its initial weights: the latency is the same.

#include <bmpc/bmpc.hpp>
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <exception>
#include <string>
#include <thread>
#include <vector>

#include "point_mass/dims.hpp"

namespace {

using Clock = std::chrono::steady_clock;

struct Options {
  std::string preset = "point_mass";
  std::string checkpoint;
  int threads = 2;
  long policy_steps = 5000;
  double policy_rate = 1000.0;
  long planner_steps = 200;
  double planner_rate = 50.0;
};

struct Latency {
  double median_us, p99_us, max_us;
  long overruns;
  double episode_return;
};

// One control loop at `rate` Hz: read the state, compute the action, apply it, then
// sleep until the next period. Latency is the compute time of the action alone.
template <typename AgentT>
Latency control_loop(AgentT& agent, bmpc::ActingPolicy policy, long steps, double rate,
                     std::vector<double>& latency_us) {
  bmpc::PointMass env(static_cast<int>(std::min<long>(steps, 1'000'000)));
  auto obs = env.reset(42);
  const auto period = std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(1.0 / rate));
  latency_us.assign(static_cast<std::size_t>(steps), 0.0);  // allocated before the loop
  long overruns = 0;
  double total = 0;
  auto next = Clock::now() + period;
  for (long t = 0; t < steps; ++t) {
    const auto start = Clock::now();
    const auto& decision = agent.act(obs, t == 0, true, policy);
    const auto done = Clock::now();
    const auto result = env.step(decision.action);
    obs = result.observation;
    total += result.reward;
    latency_us[static_cast<std::size_t>(t)] = std::chrono::duration<double, std::micro>(done - start).count();
    if (done > next) {
      ++overruns;
      next = done + period;  // skip the missed period rather than bursting
    } else {
      std::this_thread::sleep_until(next);
      next += period;
    }
  }
  std::vector<double> sorted = latency_us;
  std::sort(sorted.begin(), sorted.end());
  const auto at = [&](double q) { return sorted[static_cast<std::size_t>(q * static_cast<double>(sorted.size() - 1))]; };
  return {at(0.5), at(0.99), sorted.back(), overruns, total};
}

// The rate is met when the compute latency fits the period; missed deadlines also count
// late wake-ups of the thread, which depend on the operating system's scheduling.
void report(const char* what, double rate, long steps, const Latency& l) {
  const double budget_us = 1e6 / rate;
  const char* verdict = l.max_us < budget_us   ? "rate met"
                        : l.p99_us < budget_us ? "rate met at p99, not at max"
                                               : "rate NOT met";
  std::printf("%-15s %6.0f Hz (budget %.0f us), %ld steps: median %.1f us, p99 %.1f us, max %.1f us -> %s; "
              "missed deadlines %ld\n",
              what, rate, budget_us, steps, l.median_us, l.p99_us, l.max_us, verdict, l.overruns);
}

template <bmpc::Dims D>
int run(const Options& o, const char* name) {
  bmpc::AgentConfig config;
  config.episode_length = 50;
  config.planner.threads = o.threads;
  bmpc::Agent<bmpc::PointMass, D> agent(config, 1000);
  if (!o.checkpoint.empty()) {
    bmpc::load_checkpoint(agent, o.checkpoint);
    std::printf("loaded %s\n", o.checkpoint.c_str());
  }
  std::printf("preset %s (latent %d, mlp %d, enc %d), planner: %d samples, %d iterations, %d thread(s)\n", name,
              D.latent, D.mlp, D.enc, config.planner.num_samples, agent.planner().iterations(), o.threads);
  std::vector<double> latency;
  const Latency policy = control_loop(agent, bmpc::ActingPolicy::network, o.policy_steps, o.policy_rate, latency);
  report("network policy", o.policy_rate, o.policy_steps, policy);
  const Latency planner = control_loop(agent, bmpc::ActingPolicy::planner, o.planner_steps, o.planner_rate, latency);
  report("MPC planner", o.planner_rate, o.planner_steps, planner);
  return 0;
}

double positive(const char* flag, const char* value) {
  char* end = nullptr;
  const double v = std::strtod(value, &end);
  if (end == value || *end != '\0' || !(v > 0)) {
    std::fprintf(stderr, "%s needs a positive number, got '%s'\n", flag, value);
    std::exit(2);
  }
  return v;
}

}  // namespace

int main(int argc, char** argv) try {
  Options o;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    const bool has = i + 1 < argc;
    if (has && a == "--preset") o.preset = argv[++i];
    else if (has && a == "--checkpoint") o.checkpoint = argv[++i];
    else if (has && a == "--threads") o.threads = static_cast<int>(positive("--threads", argv[++i]));
    else if (has && a == "--policy-steps") o.policy_steps = static_cast<long>(positive("--policy-steps", argv[++i]));
    else if (has && a == "--policy-rate") o.policy_rate = positive("--policy-rate", argv[++i]);
    else if (has && a == "--planner-steps") o.planner_steps = static_cast<long>(positive("--planner-steps", argv[++i]));
    else if (has && a == "--planner-rate") o.planner_rate = positive("--planner-rate", argv[++i]);
    else {
      std::fprintf(stderr,
                   "usage: %s [--preset point_mass|small|1m] [--checkpoint FILE] [--threads T]\n"
                   "          [--policy-steps N] [--policy-rate HZ] [--planner-steps N] [--planner-rate HZ]\n",
                   argv[0]);
      return 2;
    }
  }
  if (o.preset == "point_mass") return run<examples::point_mass_dims>(o, "point_mass");
  if (o.preset == "small") return run<bmpc::PresetSmall<4, 2>>(o, "small");
  if (o.preset == "1m") return run<bmpc::Preset1M<4, 2>>(o, "1m");
  std::fprintf(stderr, "unknown preset '%s' (known: point_mass, small, 1m)\n", o.preset.c_str());
  return 2;
} catch (const std::exception& e) {
  std::fprintf(stderr, "error: %s\n", e.what());
  return 1;
}
