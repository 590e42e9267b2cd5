#pragma once
// The command lines of bmpc-train and bmpc-eval; shared by the programs and the
// command-line fuzzer. Exit codes of both programs: 0 done, 1 an error while running
// (its message on stderr), 2 a command line that is not valid, 128 + N a training run
// stopped by signal N with a checkpoint (docs/mujoco.md).

#include <bmpc/io/config_text.hpp>
#include <bmpc/version.hpp>

#include <fstream>
#include <iterator>
#include <set>
#include <string>
#include <type_traits>

#include "command_line.hpp"
#include "programs/options.hpp"

namespace programs {

using examples::kExitError;
using examples::kExitUsage;

inline std::string version_text() {
  return "bmpc " + std::to_string(bmpc::version_major) + "." + std::to_string(bmpc::version_minor) + "." +
         std::to_string(bmpc::version_patch);
}

// Parses the command line with --version; returns -1 to go on, or the exit code
// (examples::parse_command_line).
inline int parse_command_line(CLI::App& app, int argc, char** argv) {
  app.set_version_flag("--version", version_text());
  return examples::parse_command_line(app, argc, argv);
}

// A run's whole configuration as config.toml holds it: [agent], [trainer] and, for an
// online run, [online].
struct RunConfig {
  bmpc::AgentConfig agent;
  bmpc::TrainerConfig trainer;
  bmpc::OnlineConfig online;
  template <typename V>
  void visit_fields(V&& v) {
    bmpc::io::visit_prefixed(agent, v, "agent.");
    bmpc::io::visit_prefixed(trainer, v, "trainer.");
    bmpc::io::visit_prefixed(online, v, "online.");
  }
};

namespace detail {

// Settings that bmpc-train's own options own (--seed sets two of them, the task's
// episode length is fixed): they get no --<key> option.
inline const std::set<std::string, std::less<>>& owned_settings() {
  static const std::set<std::string, std::less<>> owned = {
      "agent.recipe", "agent.seed", "agent.seed_steps", "agent.episode_length", "agent.model.episodic",
      "trainer.task", "trainer.preset", "trainer.total_steps", "trainer.eval_every", "trainer.eval_episodes",
      "trainer.checkpoint_every", "trainer.env_seed", "online.update_ratio", "online.publish_every",
      "online.plan_budget_ms", "online.actor_threads"};
  return owned;
}

// Adds one option per setting of a configuration: --planner.num_samples for
// agent.planner.num_samples, --trainer.export_policy for trainer.export_policy; the
// default shown is the spec's. A given value is kept as TOML text and checked when the
// settings are applied (resolve_run).
struct SettingOptions {
  CLI::App& app;
  TrainOptions& o;
  template <typename T>
  void field(std::string_view name, T& value, const char* help) {
    const std::string key(name);
    if (owned_settings().count(key) != 0) return;
    const std::string option = key.rfind("agent.", 0) == 0 ? key.substr(6) : key;
    const std::string group = option.find('.') == std::string::npos ? "agent" : option.substr(0, option.find('.'));
    auto* opt = app.add_option_function<std::string>(
        "--" + option,
        [&settings = o.settings, key](const std::string& raw) {
          constexpr bool text = std::is_same_v<T, std::string> || bmpc::io::detail::NamedEnum<T>;
          settings.emplace_back(key, text ? bmpc::io::detail::quote(raw) : raw);
        },
        help);
    bmpc::io::detail::Writer line;  // "k = value\n"
    line.field("k", value, help);
    std::string shown = line.text.substr(4, line.text.size() - 5);
    if (shown.size() >= 2 && shown.front() == '"') shown = shown.substr(1, shown.size() - 2);
    opt->default_str(shown)->type_name("")->group("settings: " + group);
  }
};

}  // namespace detail

// Ranges with readable messages ("not in range 1 to 1099511627776").
inline const CLI::Range kPositive(1L, 1L << 40);
inline const CLI::Range kNonNegative(0L, 1L << 40);

// The camera's settings of both programs' recordings (docs/video.md).
inline void add_camera_options(CLI::App& app, VideoOptions& v) {
  app.add_option("--camera", v.camera, "camera of the recordings: a camera of the task's model, or free (default: its first)")
      ->group("video");
  app.add_option("--width", v.width, "frame width in pixels")->capture_default_str()->check(CLI::Range(16, 4096))->group("video");
  app.add_option("--height", v.height, "frame height in pixels")->capture_default_str()->check(CLI::Range(16, 4096))->group("video");
  app.add_option("--fps", v.fps, "video frame rate (default: the task's agent-step rate, one frame per step)")
      ->check(CLI::PositiveNumber)->group("video");
  app.add_option("--video-format", v.format, "mp4 (through ffmpeg; PNG frames when it is missing) or png")
      ->capture_default_str()->check(CLI::IsMember({"mp4", "png"}))->group("video");
}

// bmpc-train's options. A later value wins, so that scripts can pass defaults and their
// callers override them.
inline void add_train_options(CLI::App& app, TrainOptions& o, bool& list) {
  app.option_defaults()->multi_option_policy(CLI::MultiOptionPolicy::TakeLast);
  app.add_option("--task", o.task, "task name, e.g. cartpole-swingup (see --list)")->capture_default_str();
  app.add_option("--steps", o.steps, "agent steps (each is 2 control steps)")->capture_default_str()->check(kPositive);
  app.add_option("--seed", o.seed, "seed of the agent and the environment")->capture_default_str()->check(kNonNegative);
  app.add_option("--preset", o.preset, "model size: cpu, small, 1m or 5m")->capture_default_str();
  app.add_option("--recipe", o.recipe, "learning recipe: bmpc, tdmpc2, variant1, variant2, variant3, variant3_released")
      ->capture_default_str();
  app.add_flag("--episodic", o.episodic, "learn terminations (tasks that terminate turn it on by themselves)");
  app.add_option("--threads", o.threads, "threads of the planner and the update")->capture_default_str()->check(CLI::Range(1, 256));
  app.add_option("--eval-every", o.eval_every, "steps between evaluations")->capture_default_str()->check(kPositive);
  app.add_option("--eval-episodes", o.eval_episodes, "episodes per evaluation")->capture_default_str()->check(kNonNegative);
  app.add_option("--checkpoint-every", o.checkpoint_every, "steps between checkpoints (0: at the end only)")
      ->capture_default_str()->check(kNonNegative);
  app.add_option("--seed-steps", o.seed_steps, "random-action steps before the first update (-1: max(1000, 5 x episode length) = 2500)")
      ->capture_default_str()->check(CLI::Range(-1L, 1L << 40));
  app.add_option("--stop-at", o.stop_at, "stop (with a checkpoint) at the first episode end at or after this step")
      ->check(kNonNegative);
  app.add_flag("--no-timing", o.no_timing,
               "leave plan_ms, steps_per_s and wall_s empty in metrics.csv: the same seed and threads then "
               "write the same file");
  app.add_flag("--online", o.online,
               "learn as on a robot (docs/online.md): the task runs in wall-clock time, an actor acts while a "
               "learner thread updates")->group("online");
  app.add_option("--control-period-ms", o.control_period_ms,
                 "--online: the control period (0: the task's agent step in simulated time)")
      ->capture_default_str()->check(CLI::Range(0.0, 10000.0))->group("online");
  app.add_option("--update-ratio", o.online_config.update_ratio, "--online: updates per environment step after the seed phase")
      ->capture_default_str()->check(CLI::Range(1e-3, 1000.0))->group("online");
  app.add_option("--publish-every", o.online_config.publish_every, "--online: updates between weight snapshots for the actor")
      ->capture_default_str()->check(kPositive)->group("online");
  app.add_option("--plan-budget-ms", o.online_config.plan_budget_ms,
                 "--online: the time budget of the actor's plans (fewer MPPI iterations when they would run past it; 0: none)")
      ->capture_default_str()->check(CLI::Range(0.0, 1e6))->group("online");
  app.add_option("--actor-threads", o.online_config.actor_threads,
                 "--online: the actor's planner threads (--threads are the learner's)")
      ->capture_default_str()->check(CLI::Range(1, 256))->group("online");
  app.add_option("--out", o.out, "output folder (default out/<task>-<recipe>-<preset>-s<seed>)");
  app.add_option("--resume", o.resume, "continue from this checkpoint")->check(CLI::ExistingFile);
  app.add_option("--config", o.config,
                 "replay a run's config.toml: its settings are the defaults of every option not given")
      ->check(CLI::ExistingFile);
  app.add_flag("--list", list, "list the tasks and compiled presets, then exit");
  app.add_option("--video-every", o.video.every,
                 "record the first evaluation episode every this many steps into <out>/videos (0: never)")
      ->capture_default_str()->check(kNonNegative)->group("video");
  add_camera_options(app, o.video);
  // Every other run-time setting of the agent, its model, learner and planner, and of
  // the trainer, named as in config.toml.
  RunConfig defaults;
  defaults.visit_fields(detail::SettingOptions{app, o});
}

// Merges bmpc-train's command line into o.agent, o.trainer and o.online_config (a file
// with [online] also sets o.online): the spec's defaults with
// the recipe's switches, or the file of --config (as it is: its resolved values too);
// then the options that were given (every one without --config); then the --<key>
// settings. Throws bmpc::ConfigError naming a setting whose value is not valid; the
// agent's and trainer's own validation runs when they are built.
inline void resolve_run(const CLI::App& app, TrainOptions& o) {
  RunConfig run;
  const bool from_file = !o.config.empty();
  if (from_file) {
    std::ifstream in(o.config, std::ios::binary);
    const std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    if (!in.good() && !in.eof()) throw bmpc::ConfigError(o.config.string() + ": cannot be read");
    bmpc::io::config_from_text(text, run, o.config.string());
    o.online = o.online || text.find("\n[online]\n") != std::string::npos;  // an online run's file
  }
  auto take = [&](const char* option) { return !from_file || app.count(option) > 0; };
  if (take("--recipe")) run.agent = bmpc::apply_recipe(run.agent, recipe_named(o.recipe));
  if (take("--task")) run.trainer.task = o.task;
  if (take("--preset")) run.trainer.preset = o.preset;
  if (take("--steps")) run.trainer.total_steps = o.steps;
  if (take("--seed")) {
    run.agent.seed = static_cast<std::uint64_t>(o.seed);
    run.trainer.env_seed = static_cast<std::uint64_t>(o.seed) * 1'000'003ull;
  }
  if (take("--seed-steps")) run.agent.seed_steps = o.seed_steps;
  if (take("--eval-every")) run.trainer.eval_every = o.eval_every;
  if (take("--eval-episodes")) run.trainer.eval_episodes = o.eval_episodes;
  if (take("--checkpoint-every")) run.trainer.checkpoint_every = o.checkpoint_every;
  if (take("--episodic")) run.agent.model.episodic = o.episodic;
  if (take("--update-ratio")) run.online.update_ratio = o.online_config.update_ratio;
  if (take("--publish-every")) run.online.publish_every = o.online_config.publish_every;
  if (take("--plan-budget-ms")) run.online.plan_budget_ms = o.online_config.plan_budget_ms;
  if (take("--actor-threads")) run.online.actor_threads = o.online_config.actor_threads;
  std::string given;
  for (const auto& [key, value] : o.settings) given += key + " = " + value + "\n";
  bmpc::io::config_from_text(given, run, "the command line");
  o.agent = run.agent;
  o.trainer = run.trainer;
  o.online_config = run.online;
  o.task = run.trainer.task;
  o.preset = run.trainer.preset;
  o.recipe = names(run.agent.recipe)[static_cast<std::size_t>(run.agent.recipe)];
  o.steps = run.trainer.total_steps;
  o.seed = static_cast<long>(run.agent.seed);
}

// bmpc-eval's options.
inline void add_eval_options(CLI::App& app, EvalOptions& o) {
  app.option_defaults()->multi_option_policy(CLI::MultiOptionPolicy::TakeLast);
  app.add_option("checkpoint", o.checkpoint, "checkpoint.bin or policy.bin of a bmpc-train run")
      ->required()->check(CLI::ExistingFile);
  app.add_option("--task", o.task, "task (default: the one the checkpoint records)");
  app.add_option("--preset", o.preset, "model preset (default: the compiled one of the file's sizes)");
  app.add_option("--episodes", o.episodes, "episodes per policy")->capture_default_str()->check(kPositive);
  app.add_option("--threads", o.threads, "planner threads")->capture_default_str()->check(CLI::Range(1, 256));
  app.add_option("--policy", o.policy, "which policy acts: mpc (the planner), network or both")
      ->capture_default_str()->check(CLI::IsMember({"mpc", "network", "both"}));
  app.add_option("--seed", o.seed, "seed of the evaluation episodes and the planner")->capture_default_str()
      ->check(kNonNegative);
  app.add_option("--precision", o.precision, "products of both policies: fp32 or bf16 (docs/performance.md, Kernels)")
      ->capture_default_str()->check(CLI::IsMember({"fp32", "bf16"}));
  app.add_flag("--bf16-agreement", o.bf16_agreement,
               "at every step of the MPC episodes, plan in fp32 and in bf16 from the observation with the same draws, "
               "and report how close the two plans are");
  app.add_option("--out", o.out, "write per-episode returns and summaries: FILE.json as JSON, otherwise CSV");
  app.add_option("--video", o.video.dir, "write a video of every episode into this folder (<policy>-episode<k>.mp4)")
      ->group("video");
  app.add_option("--filmstrip", o.video.filmstrip,
                 "write a PNG of frames across the first episode (FILE, or FILE-<policy>.png with both policies)")
      ->group("video");
  app.add_option("--filmstrip-frames", o.video.filmstrip_frames, "frames in the filmstrip")->capture_default_str()
      ->check(CLI::Range(2, 64))->group("video");
  add_camera_options(app, o.video);
}

}  // namespace programs
