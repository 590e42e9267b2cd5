#pragma once
// What bmpc-train and bmpc-eval ask of an agent instantiation, and the table of
// instantiations (one per task size and model preset, each compiled in its own file).

#include <bmpc/agent/config.hpp>
#include <bmpc/agent/online_learner.hpp>
#include <bmpc/agent/trainer_config.hpp>
#include <bmpc/core/dims.hpp>
#include <bmpc/distributed/communicator.hpp>
#include <bmpc/model/recipe.hpp>

#include <filesystem>
#include <string>
#include <utility>
#include <vector>

namespace programs {

// The recordings of both programs (docs/video.md; recording.hpp records them).
struct VideoOptions {
  std::filesystem::path dir;  // bmpc-eval: a video per episode here; empty: none
  std::string camera;         // a camera of the model; "": its first, "free": the free camera
  int width = 480, height = 480;
  double fps = 0;             // 0: one frame per agent step at the task's rate
  std::string format = "mp4";  // mp4 (PNG frames when ffmpeg is missing) or png
  std::filesystem::path filmstrip;  // bmpc-eval: a filmstrip PNG of the first episode per policy
  int filmstrip_frames = 6;
  long every = 0;             // bmpc-train: record one evaluation episode every this many steps
  bool any() const { return !dir.empty() || !filmstrip.empty() || every > 0; }
};

struct TrainOptions {
  std::string task = "cartpole-swingup";
  std::string preset = "cpu";
  std::string recipe = "bmpc";  // docs/recipes.md
  bool episodic = false;        // learn terminations (on by itself for tasks that terminate)
  long steps = 100'000;
  long seed = 1;
  int threads = 2;
  long eval_every = 10'000;
  int eval_episodes = 10;
  long checkpoint_every = 10'000;
  long stop_at = -1;     // stop at the first episode end at or after this step (-1: run to steps)
  long seed_steps = -1;  // -1: max(1000, 5 · episode length) = 2500
  bool no_timing = false;  // leave the timing columns of metrics.csv empty (reproducible files)
  // --online (docs/online.md): the task in wall-clock time, an actor and a learner thread.
  bool online = false;
  double control_period_ms = 0;   // 0: the task's own (its agent step in simulated time)
  bmpc::OnlineConfig online_config;
  std::filesystem::path out;
  std::filesystem::path resume;
  std::filesystem::path config;  // a config.toml to replay (--config)
  VideoOptions video;            // --video-every and the camera's settings
  bmpc::Communicator* comm = nullptr;  // --mpi: the ranks training together; null: one process
  // Settings given as --<key> <value>: config.toml's key ("agent.planner.num_samples")
  // and the value as TOML text, in the order given.
  std::vector<std::pair<std::string, std::string>> settings;
  // The run's configuration once resolve_run() has merged all of the above.
  bmpc::AgentConfig agent;
  bmpc::TrainerConfig trainer;
};

struct EvalOptions {
  std::string task;    // empty: the one the checkpoint records
  std::string preset;  // empty: the compiled preset of the file's sizes
  std::filesystem::path checkpoint;
  std::string policy = "both";  // mpc, network or both
  int episodes = 10;
  int threads = 2;
  long seed = 1;
  std::string precision = "fp32";  // of both policies' products: fp32 or bf16
  bool bf16_agreement = false;     // compare fp32 and bf16 plans along the MPC episodes
  long step = -1;  // the training step the file was written at (-1: not recorded)
  std::filesystem::path out;  // per-episode returns and summaries: .json, otherwise CSV
  VideoOptions video;         // --video, --filmstrip and the camera's settings
};

// One compiled agent: sizes, preset name, entry points. It serves every recipe r with
// recipe_dims(base, r) == dims.
struct Instance {
  bmpc::Dims dims;
  bmpc::Dims base;  // the preset's sizes before a recipe's shape
  const char* preset;
  const char* sizes;  // "latent 64, mlp 128, enc 64"
  int (*train)(const TrainOptions&);
  int (*evaluate)(const EvalOptions&);
};

// Every compiled instance (generated at configure time).
const std::vector<Instance>& instances();
// The recipe named `name`; throws std::invalid_argument listing the known ones.
bmpc::Recipe recipe_named(const std::string& name);
// The instance for a task, preset and recipe; throws std::invalid_argument naming what exists.
const Instance& find_instance(const std::string& task, const std::string& preset, bmpc::Recipe recipe);
// The instance of exactly these sizes (and of `preset` unless it is empty); throws
// std::invalid_argument naming what exists.
const Instance& find_instance(const bmpc::Dims& dims, const std::string& preset);

}  // namespace programs
