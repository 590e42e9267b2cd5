// Deployment without the trainer (docs/deployment.md): loads an exported model
// (policy.bin, written by the trainer beside each checkpoint) and runs the point-mass
// task in fixed-rate control loops with
//   (a) the network policy alone (bmpc::Policy: encoder and policy weights only),
//   (b) the MPC planner with every iteration (bmpc::Model + bmpc::Mppi, no learner),
//   (c) the planner with a time budget per plan, so that it keeps its deadline,
// reporting per-step latency (median, p99, max), missed deadlines and, for (b) and (c),
// the mean return over evaluation episodes: what the budget costs.
//
//   bmpc_deploy [--preset point_mass|small|1m] [--model FILE] [--threads T]
//               [--policy-steps N] [--policy-rate HZ] [--planner-steps N] [--planner-rate HZ]
//               [--budget-ms MS] [--episodes N]
//
// Without --model the weights are freshly initialised: the latency is the same, the
// returns mean nothing.

#include "command_line.hpp"
#include <bmpc/bmpc.hpp>
#include <algorithm>
#include <chrono>
#include <cmath>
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
  std::string model;
  int threads = 2;
  long policy_steps = 5000;
  double policy_rate = 1000.0;
  long planner_steps = 200;
  double planner_rate = 50.0;
  double budget_ms = -1;  // -1: 90 % of the planner's period
  long episodes = 5;
};

struct Latency {
  double median_us, p99_us, max_us;
  long overruns;
  double mean_iterations;
  int min_iterations;
};

// One control loop at `rate` Hz: read the state, compute the action, apply it, then
// sleep until the next period. Latency is the compute time of the action alone.
// `decide(obs, t)` returns the action and the MPPI iterations it ran (0 for the policy).
template <typename Decide>
Latency control_loop(Decide&& decide, long steps, double rate, std::vector<double>& latency_us) {
  bmpc::PointMass env(50);
  auto obs = env.reset(42);
  const auto period = std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(1.0 / rate));
  latency_us.assign(static_cast<std::size_t>(steps), 0.0);  // allocated before the loop
  long overruns = 0, iterations = 0;
  int min_iterations = 1 << 30;
  auto next = Clock::now() + period;
  for (long t = 0; t < steps; ++t) {
    const auto start = Clock::now();
    const auto [action, its] = decide(obs, t);
    const auto done = Clock::now();
    iterations += its;
    min_iterations = std::min(min_iterations, its);
    auto result = env.step(action);
    if (result.truncated) result.observation = env.reset(static_cast<std::uint64_t>(t));
    obs = result.observation;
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
  return {at(0.5), at(0.99), sorted.back(), overruns, static_cast<double>(iterations) / static_cast<double>(steps),
          min_iterations};
}

// The rate is met when the compute latency fits the period; missed deadlines also count
// late wake-ups of the thread, which depend on the operating system's scheduling.
void report(const char* what, double rate, long steps, const Latency& l) {
  const double budget_us = 1e6 / rate;
  const char* verdict = l.max_us < budget_us   ? "rate met"
                        : l.p99_us < budget_us ? "rate met at p99, not at max"
                                               : "rate NOT met";
  std::printf("%-22s %6.0f Hz (period %.0f us), %ld steps: median %.1f us, p99 %.1f us, max %.1f us -> %s; "
              "missed deadlines %ld",
              what, rate, budget_us, steps, l.median_us, l.p99_us, l.max_us, verdict, l.overruns);
  if (l.mean_iterations > 0) std::printf("; MPPI iterations mean %.2f, min %d", l.mean_iterations, l.min_iterations);
  std::printf("\n");
}

// Mean and standard deviation of the return of `episodes` 50-step point-mass episodes
// planned with `budget` (a = a*), from resets the training never saw, through the
// library's episode loop.
template <typename Planner, typename Model>
bmpc::EvalResult planner_returns(Planner& planner, const Model& model, long episodes, std::chrono::nanoseconds budget) {
  std::vector<double> returns;
  for (long e = 0; e < episodes; ++e) {
    bmpc::PointMass env(50);
    const bmpc::EpisodeOutcome out = bmpc::run_episode(
        env, 5'000'000 + static_cast<std::uint64_t>(e), 50, [&](const bmpc::Observation<Model::obs_dim>& obs, bool first) {
          return &planner.plan(model, obs, {.first_step = first, .noise = bmpc::Noise::none, .budget = budget}).action;
        });
    if (out.bad == nullptr) returns.push_back(out.total);
  }
  return bmpc::EvalResult::of(returns);
}

template <bmpc::Dims D>
int run(const Options& o, const char* name) {
  // The model: from the exported file, or freshly initialised with the default settings.
  bmpc::ModelFile<D> file{bmpc::Model<D>(bmpc::ModelConfig{.discount = 0.95}), bmpc::DeployConfig{}};
  if (!o.model.empty()) {
    file = bmpc::load_model<D>(o.model);
    std::printf("loaded %s\n", o.model.c_str());
  } else {
    bmpc::Rng rng(1);
    file.model.initialize(rng);
  }
  bmpc::Policy<D> policy(file.model);
  bmpc::ThreadPool pool(o.threads);
  bmpc::Mppi planner(file.model, file.config.planner, pool, 1, 7);
  std::printf("preset %s (latent %d, mlp %d, enc %d), planner: %d samples, %d iterations, %d thread(s); "
              "policy object %.1f KiB\n",
              name, D.latent, D.mlp, D.enc, file.config.planner.num_samples, planner.iterations(), o.threads,
              static_cast<double>(policy.resident_bytes()) / 1024.0);

  std::vector<double> latency;
  const Latency pi = control_loop(
      [&](const bmpc::Observation<D.obs>& obs, long) { return std::pair{policy.act(obs), 0}; }, o.policy_steps,
      o.policy_rate, latency);
  report("network policy", o.policy_rate, o.policy_steps, pi);

  auto plan_loop = [&](std::chrono::nanoseconds budget) {
    planner.reset();
    return control_loop(
        [&](const bmpc::Observation<D.obs>& obs, long t) {
          const auto& plan = planner.plan(file.model, obs,
                                          {.first_step = t % 50 == 0, .noise = bmpc::Noise::none, .budget = budget});
          return std::pair{plan.action, plan.iterations};
        },
        o.planner_steps, o.planner_rate, latency);
  };
  const double budget_ms = o.budget_ms > 0 ? o.budget_ms : 0.9 * 1000.0 / o.planner_rate;
  const auto budget = std::chrono::duration_cast<std::chrono::nanoseconds>(std::chrono::duration<double, std::milli>(budget_ms));
  report("MPC planner, full", o.planner_rate, o.planner_steps, plan_loop(std::chrono::nanoseconds(0)));
  char label[64];
  std::snprintf(label, sizeof(label), "MPC planner, %.1f ms", budget_ms);
  report(label, o.planner_rate, o.planner_steps, plan_loop(budget));

  if (o.episodes > 0) {
    const auto full = planner_returns(planner, file.model, o.episodes, std::chrono::nanoseconds(0));
    const auto budgeted = planner_returns(planner, file.model, o.episodes, budget);
    std::printf("returns over %ld episodes (of at most 50): full plan %.2f ± %.2f, %.1f ms budget %.2f ± %.2f "
                "(%+.1f %%)\n",
                o.episodes, full.mean, full.std, budget_ms, budgeted.mean, budgeted.std,
                full.mean != 0 ? 100.0 * (budgeted.mean - full.mean) / full.mean : 0.0);
  }
  return 0;
}

}  // namespace

int main(int argc, char** argv) try {
  Options o;
  CLI::App app{"Runs an exported model in fixed-rate control loops: the network policy and the MPC planner."};
  app.add_option("--preset", o.preset, "model sizes: point_mass, small or 1m")->capture_default_str()
      ->check(CLI::IsMember({"point_mass", "small", "1m"}));
  app.add_option("--model", o.model, "policy.bin or checkpoint.bin to load (default: a freshly initialised model)")
      ->check(CLI::ExistingFile);
  app.add_option("--threads", o.threads, "planner threads")->capture_default_str()->check(CLI::Range(1, 256));
  app.add_option("--policy-steps", o.policy_steps, "control steps of the network policy's loop")
      ->capture_default_str()->check(CLI::Range(1L, 1L << 40));
  app.add_option("--policy-rate", o.policy_rate, "the network policy's rate in Hz")->capture_default_str()
      ->check(CLI::PositiveNumber);
  app.add_option("--planner-steps", o.planner_steps, "control steps of the planner's loops")
      ->capture_default_str()->check(CLI::Range(1L, 1L << 40));
  app.add_option("--planner-rate", o.planner_rate, "the planner's rate in Hz")->capture_default_str()
      ->check(CLI::PositiveNumber);
  app.add_option("--budget-ms", o.budget_ms, "the planner's time budget per step (default: 90 % of its period)")
      ->check(CLI::PositiveNumber);
  app.add_option("--episodes", o.episodes, "episodes of returns, full plan against budgeted (0: none)")
      ->capture_default_str()->check(CLI::Range(0L, 1L << 20));
  if (const int code = examples::parse_command_line(app, argc, argv); code >= 0) return code;
  if (o.preset == "point_mass") return run<examples::point_mass_dims>(o, "point_mass");
  if (o.preset == "small") return run<bmpc::PresetSmall<4, 2>>(o, "small");
  if (o.preset == "1m") return run<bmpc::Preset1M<4, 2>>(o, "1m");
  std::fprintf(stderr, "error: unknown preset '%s' (known: point_mass, small, 1m)\n", o.preset.c_str());
  return examples::kExitUsage;
} catch (const std::exception& e) {
  std::fprintf(stderr, "error: %s\n", e.what());
  return examples::kExitError;
}
