#pragma once
// What bmpc-train and bmpc-eval ask of an agent instantiation, and the table of
// instantiations (one per task size and model preset, each compiled in its own file).

#include <filesystem>
#include <string>
#include <vector>

namespace programs {

struct TrainOptions {
  std::string task = "cartpole-swingup";
  std::string preset = "cpu";
  long steps = 100'000;
  long seed = 1;
  int threads = 2;
  long eval_every = 10'000;
  int eval_episodes = 10;
  long checkpoint_every = 10'000;
  long stop_at = -1;     // stop at the first episode end at or after this step (-1: run to steps)
  long seed_steps = -1;  // -1: the spec's max(1000, 5 · episode length) = 2500
  bool no_timing = false;  // leave the timing columns of metrics.csv empty (reproducible files)
  std::filesystem::path out;
  std::filesystem::path resume;
};

struct EvalOptions {
  std::string task;
  std::string preset;
  std::filesystem::path checkpoint;
  int episodes = 10;
  int threads = 2;
  long seed = 1;
};

// One compiled agent: sizes, preset name and entry points.
struct Instance {
  int obs_dim;
  int action_dim;
  const char* preset;
  const char* sizes;  // "latent 64, mlp 128, enc 64"
  int (*train)(const TrainOptions&);
  int (*evaluate)(const EvalOptions&);
};

// Every compiled instance (generated at configure time).
const std::vector<Instance>& instances();
// The instance for a task and preset; throws std::invalid_argument naming what exists.
const Instance& find_instance(const std::string& task, const std::string& preset);

// The file next to a checkpoint that records how its run was started.
inline std::filesystem::path run_file(const std::filesystem::path& dir) { return dir / "run.txt"; }

}  // namespace programs
