#pragma once
// Training and evaluation of one agent instantiation on a MuJoCo task; included only by
// the generated instance files, so that each agent is compiled once, in its own unit.

#include <bmpc/bmpc.hpp>

#include <chrono>
#include <cstdio>
#include <memory>
#include <optional>
#include <string>
#include <type_traits>
#include <unistd.h>

#include "dmc/control_env.hpp"
#include "programs/options.hpp"
#include "programs/recording.hpp"
#include "programs/report.hpp"
#include "programs/stop_signal.hpp"

namespace programs {

// Which kernel computes the bf16 products here (the first call chooses it: nn/bf16.hpp).
inline std::string bf16_kernel_line() {
  return bmpc::nn::choose_bf16_kernel() == bmpc::nn::Bf16Kernel::hardware
             ? "bf16 products: the AVX512-BF16 kernel (vdpbf16ps), checked against the emulated one"
             : "bf16 products: the emulated kernel (no AVX512-BF16 here, or it disagreed)";
}

inline void print_eval(const char* what, const bmpc::EvalResult& mpc, const bmpc::EvalResult& policy) {
  std::printf("%s: MPC policy %.1f ± %.1f, network policy %.1f ± %.1f (%d episodes each)\n", what, mpc.mean,
              mpc.std, policy.mean, policy.std, mpc.episodes);
}

template <int Obs, int Act, bmpc::Dims D>
int train(const TrainOptions& o) {
  // --online runs the training task in wall-clock time (docs/online.md); evaluation and
  // every other run are unpaced (a period of 0).
  using Env = bmpc::RealTime<dmc::DmcEnv<Obs, Act>>;
  if (o.online && o.comm != nullptr && o.comm->size() > 1) {
    throw bmpc::ConfigError("--online runs on one process, not with --mpi");
  }
  Env train_env = [&] {
    dmc::DmcEnv<Obs, Act> inner = dmc::make_dmc_env<Obs, Act>(o.task);
    double ms = 0;  // unpaced
    if (o.online) {  // the task's agent step in simulated time, unless --control-period-ms says otherwise
      const mjModel* m = inner.inner().task().physics().model();
      ms = o.control_period_ms > 0 ? o.control_period_ms
                                   : 1e3 * m->opt.timestep * dmc::task_info(o.task).sub_steps * dmc::kActionRepeat;
    }
    return Env(std::move(inner), std::chrono::nanoseconds(static_cast<long long>(ms * 1e6)));
  }();
  Env eval_env(dmc::make_dmc_env<Obs, Act>(o.task), std::chrono::nanoseconds(0));
  // Across processes (docs/distributed.md) rank r > 0 has its own seeds and its own
  // folder <out>/rank<r>; rank 0 is the single-process run, and the only one that prints.
  bmpc::Communicator& comm = o.comm != nullptr ? *o.comm : bmpc::single_process();
  const int rank = comm.rank();
  const std::string rank_folder = "rank" + std::to_string(rank);
  bmpc::AgentConfig config = o.agent;
  config.model.episodic = config.model.episodic || dmc::task_info(o.task).terminates;
  config.episode_length = dmc::kAgentStepsPerEpisode;  // the task's time limit
  config.seed += 7919ull * static_cast<std::uint64_t>(rank);
  bmpc::ThreadPool pool(o.threads);
  auto agent = std::make_unique<bmpc::Agent<D>>(config, o.trainer.total_steps, pool);
  // Several processes: rank 0's weights everywhere, and the ranks' run shared.
  std::unique_ptr<bmpc::RunGroup<D>> group;
  if (comm.size() > 1) {
    group = std::make_unique<bmpc::DistributedRun<D>>(*agent, comm);
  } else {
    group = std::make_unique<bmpc::RunGroup<D>>();
  }

  bmpc::TrainerConfig run = o.trainer;
  run.output_dir = rank == 0 ? o.out : o.out / rank_folder;
  run.env_seed += 1'000'000ull * static_cast<std::uint64_t>(rank);
  run.export_policy = run.export_policy && rank == 0;
  run.stop_at = o.stop_at;
  run.timing_columns = !o.no_timing;
  bmpc::Trainer trainer(*agent, train_env, eval_env, run, *group);
  if (!o.resume.empty()) {
    trainer.resume(rank == 0 ? o.resume : o.resume.parent_path() / rank_folder / o.resume.filename());
  }
  bmpc::ProgressLine progress(stdout, isatty(fileno(stdout)) != 0, 15.0);
  if (rank == 0) trainer.add_observer(progress);
  bmpc::StopFlag stop(stop_requested);
  trainer.add_observer(stop);
  std::unique_ptr<VideoObserver> video;
  if (o.video.every > 0 && rank == 0) {
    video = std::make_unique<VideoObserver>(o.video, eval_env.inner().inner().task().physics(),
                                            dmc::task_info(o.task).sub_steps, dmc::kActionRepeat,
                                            dmc::kAgentStepsPerEpisode, o.out / "videos");
    trainer.add_observer(*video);
  }

  // What a run prints, rank 0 prints; the other ranks' errors still reach stderr.
  if (rank != 0 && std::freopen("/dev/null", "w", stdout) == nullptr) throw bmpc::Error("cannot quiet rank " + std::to_string(rank));
  std::printf("%s on %s (obs %d, action %d, preset %s: latent %d, mlp %d, enc %d%s), %ld steps, seed %ld, %d threads\n",
              o.recipe.c_str(), o.task.c_str(), Obs, Act, o.preset.c_str(), D.latent, D.mlp, D.enc,
              config.model.episodic ? ", episodic" : "", o.steps, o.seed, o.threads);
  if (config.precision == bmpc::nn::Precision::bf16) std::printf("%s\n", bf16_kernel_line().c_str());
  if (comm.size() > 1) {
    std::printf("%d processes: batch %d per process, %d in all; rank r > 0 writes into %s/rank<r>\n", comm.size(),
                config.batch_size, config.batch_size * comm.size(), o.out.c_str());
  }
  std::fflush(stdout);
  if (trainer.state().step >= o.steps) {
    std::printf("the checkpoint is at step %lld: this run of %ld steps is complete (raise --steps to continue)\n",
                static_cast<long long>(trainer.state().step), o.steps);
    return 0;
  }
  stop_on_signals();
  if (o.online) {
    char budget[64] = "";
    if (o.online_config.plan_budget_ms > 0) std::snprintf(budget, sizeof(budget), " within %.1f ms a plan", o.online_config.plan_budget_ms);
    std::printf("online: control period %.1f ms in wall-clock time; the actor plans on %d thread(s)%s, the learner "
                "updates on %d\n",
                1e-6 * static_cast<double>(train_env.period().count()), o.online_config.actor_threads, budget, o.threads);
    std::fflush(stdout);
    const bmpc::OnlineSummary s = trainer.run_online(o.online_config, bmpc::OnlineMode::threads);
    const bmpc::DurationHistogram& loop = train_env.loop_periods();
    std::printf("online: %ld steps recorded (%ld dropped) in %.0f s; control loop period p50 %.2f ms, p99 %.2f ms, "
                "max %.2f ms; %ld late actions\n",
                s.recorded, s.dropped, s.seconds, 1e3 * loop.quantile(0.5), 1e3 * loop.quantile(0.99),
                1e3 * loop.max(), train_env.late_actions());
    std::printf("online: %ld updates (%ld of pretraining; %ld owed, %ld missed), %.1f updates/s, update-to-data "
                "ratio %.3f after the seed phase; weights %.1f updates stale on average, %ld at most\n",
                s.updates, s.pretraining_updates, s.owed_updates, s.missed_updates, s.updates_per_second(),
                s.update_to_data(), s.mean_staleness, s.max_staleness);
  } else {
    trainer.run();
  }
  if (trainer.state().step < o.steps) {
    std::printf("stopped at step %lld of %ld; continue with --resume %s\n",
                static_cast<long long>(trainer.state().step), o.steps, trainer.checkpoint_path().c_str());
  } else {
    print_eval("final evaluation", trainer.last_eval(bmpc::ActingPolicy::planner),
               trainer.last_eval(bmpc::ActingPolicy::network));
  }
  std::printf("metrics: %s\ncheckpoint: %s\npolicy: %s\n", trainer.metrics_path().c_str(),
              trainer.checkpoint_path().c_str(), trainer.policy_path().c_str());
  return trainer.state().step < o.steps && stop_requested.load() ? stopped_exit_code() : 0;
}

// The returns of `episodes` episodes of `act(obs, first_step)` (a pointer to the action)
// through the library's episode loop, with the Trainer's evaluation seeds; with a
// recorder, a video of each into v.dir and a filmstrip of the first at `filmstrip`. An
// episode with a non-finite observation, reward or action is left out, and said so.
template <typename Env, typename Act>
std::vector<double> evaluate_episodes(Env& env, int episodes, long seed, Act&& act, EpisodeRecorder* recorder,
                                      const VideoOptions& v, const std::string& policy,
                                      const std::filesystem::path& filmstrip) {
  std::vector<double> returns;
  const dmc::Physics& physics = env.inner().task().physics();
  for (int e = 0; e < episodes; ++e) {
    const std::filesystem::path video = v.dir.empty() ? std::filesystem::path() : v.dir / (policy + "-episode" + std::to_string(e));
    const std::filesystem::path strip = e == 0 ? filmstrip : std::filesystem::path();
    const bool record = recorder != nullptr && (!video.empty() || !strip.empty());
    if (record) recorder->begin(video, strip);
    const bmpc::EpisodeOutcome out = bmpc::run_episode(
        env, bmpc::eval_seed(static_cast<std::uint64_t>(seed), static_cast<std::uint64_t>(e)),
        dmc::kAgentStepsPerEpisode, act, [&](const auto& s) {
          if (record && (s.steps == 0 || s.result != nullptr)) recorder->frame(physics, s.steps);
        });
    if (record) std::printf("%s", recorder->end().c_str());
    if (out.bad != nullptr) {
      std::printf("%s episode %d: a non-finite %s after %ld steps; left out\n", policy.c_str(), e, out.bad, out.bad_at);
      continue;
    }
    returns.push_back(out.total);
  }
  return returns;
}

// The filmstrip of `policy`: the given path, or <stem>-<policy><ext> when both policies are evaluated.
inline std::filesystem::path filmstrip_of(const EvalOptions& o, const std::string& policy) {
  if (o.video.filmstrip.empty() || o.policy != "both") return o.video.filmstrip;
  std::filesystem::path p = o.video.filmstrip;
  const std::string ext = p.has_extension() ? p.extension().string() : ".png";
  return p.replace_filename(p.stem().string() + "-" + policy + ext);
}

// Evaluates the inference model of a checkpoint or exported file: the planner with the
// settings the file records and/or the network policy alone (no learner, no buffer).
template <int Obs, int Act, bmpc::Dims D>
int evaluate(const EvalOptions& o) {
  using Env = dmc::DmcEnv<Obs, Act>;
  Env env = dmc::make_dmc_env<Obs, Act>(o.task);
  auto file = bmpc::load_model<D>(o.checkpoint);
  using Model = std::remove_reference_t<decltype(file.model)>;
  const auto precision = o.precision == "bf16" ? bmpc::nn::Precision::bf16 : bmpc::nn::Precision::fp32;
  file.model.set_precision(precision);  // before the planner makes its workspaces
  bmpc::Policy<D> policy(file.model, precision);
  bmpc::ThreadPool pool(o.threads);
  bmpc::Mppi planner(file.model, file.config.planner, pool, 1, static_cast<std::uint64_t>(o.seed));
  std::printf("%s", o.checkpoint.c_str());
  if (o.step >= 0) std::printf(" at step %ld", o.step);
  std::printf(" (%s, preset %s, %s): %d episodes per policy, seed %ld\n", o.task.c_str(), o.preset.c_str(),
              o.precision.c_str(), o.episodes, o.seed);
  if (precision == bmpc::nn::Precision::bf16 || o.bf16_agreement) std::printf("%s\n", bf16_kernel_line().c_str());
  std::unique_ptr<EpisodeRecorder> recorder;
  if (o.video.any()) {
    recorder = std::make_unique<EpisodeRecorder>(o.video, env.inner().task().physics(), dmc::task_info(o.task).sub_steps,
                                                 dmc::kActionRepeat, dmc::kAgentStepsPerEpisode);
  }
  EvalReport report{o.checkpoint.string(), o.task, o.preset, o.precision, o.step, o.seed, {}};
  if (o.policy != "network") {
    // --bf16-agreement: two more planners with the same seed, each planning every
    // observation afresh (no warm start), so that both take the same draws.
    std::optional<Model> model32, model16;
    std::optional<bmpc::Mppi<Model>> planner32, planner16;
    if (o.bf16_agreement) {
      model32.emplace(file.model);
      model32->set_precision(bmpc::nn::Precision::fp32);
      model16.emplace(file.model);
      model16->set_precision(bmpc::nn::Precision::bf16);
      planner32.emplace(*model32, file.config.planner, pool, 1, static_cast<std::uint64_t>(o.seed) + 1);
      planner16.emplace(*model16, file.config.planner, pool, 1, static_cast<std::uint64_t>(o.seed) + 1);
      report.agreement.emplace();
    }
    report.policies.push_back({"mpc", evaluate_episodes(env, o.episodes, o.seed, [&](const bmpc::Observation<Obs>& obs, bool first) {
                                 if (report.agreement) {
                                   const bmpc::PlanOptions fresh{.first_step = true, .noise = bmpc::Noise::none};
                                   const auto& p32 = planner32->plan(*model32, obs, fresh);
                                   const auto& p16 = planner16->plan(*model16, obs, fresh);
                                   report.agreement->add(p16.action, p32.action, p16.value, p32.value);
                                 }
                                 return &planner.plan(file.model, obs, {.first_step = first, .noise = bmpc::Noise::none}).action;
                               }, recorder.get(), o.video, "mpc", filmstrip_of(o, "mpc"))});
    print_returns("MPC policy", report.policies.back().returns);
    if (report.agreement) {
      const PlanAgreement& a = *report.agreement;
      std::printf("bf16 against fp32 plans: %ld of %ld steps with every action within %.2f (%.1f %%), mean largest "
                  "action difference %.4f, mean relative value difference %.2f %%\n",
                  a.close, a.steps, a.tolerance, 100.0 * static_cast<double>(a.close) / static_cast<double>(std::max(a.steps, 1L)),
                  a.largest_difference, 100.0 * a.value_difference);
    }
  }
  if (o.policy != "mpc") {
    report.policies.push_back({"network", evaluate_episodes(env, o.episodes, o.seed, [&](const bmpc::Observation<Obs>& obs, bool) {
                                 return &policy.act(obs);
                               }, recorder.get(), o.video, "network", filmstrip_of(o, "network"))});
    print_returns("network policy", report.policies.back().returns);
  }
  if (!o.out.empty()) {
    write_report(report, o.out);
    std::printf("wrote %s\n", o.out.c_str());
  }
  return 0;
}

}  // namespace programs
