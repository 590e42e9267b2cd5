// Two runs with the same seed and thread count write identical metrics and checkpoints.

#include <catch2/catch.hpp>

#include "reliability/support.hpp"

using namespace bmpc;
using namespace reliability;
namespace fs = std::filesystem;

namespace {
// Trains 600 steps (pretraining, planning, reanalysis, evaluations, checkpoints) into `out`.
void train(const fs::path& out, int threads, std::uint64_t seed) {
  ThreadPool pool(threads);
  Agent<kDims> agent(light_config(seed), 600, pool);
  PointMass train_env, eval_env;
  TrainerConfig run = quiet_run(600, out);
  run.env_seed = seed * 1000;
  Trainer trainer(agent, train_env, eval_env, run);
  trainer.run();
}
}  // namespace

TEST_CASE("the same seed and thread count give identical metrics and checkpoints", "[reliability][slow]") {
  const int threads = GENERATE(1, 2);
  const fs::path dir = temp_dir("determinism_" + std::to_string(threads));
  train(dir / "a", threads, 7);
  train(dir / "b", threads, 7);
  train(dir / "c", threads, 8);
  const std::string a = read_text(dir / "a" / "metrics.csv");
  // Every update and evaluation row is there, without the timing columns.
  CHECK(std::count(a.begin(), a.end(), '\n') == 1 + 12 + 4);
  CHECK(a.find("train,600,12,") != std::string::npos);
  CHECK(a == read_text(dir / "b" / "metrics.csv"));
  const bool same_checkpoint = read_text(dir / "a" / "checkpoint.bin") == read_text(dir / "b" / "checkpoint.bin");
  CHECK(same_checkpoint);
  // The comparison can fail: another seed gives other losses and returns.
  CHECK(a != read_text(dir / "c" / "metrics.csv"));
  fs::remove_all(dir);
}
