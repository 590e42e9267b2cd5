// Writes the fuzzers' seed corpus: real files from a short training run of the fuzz
// agent (a checkpoint with its replay buffer, one without, and the run's metrics.csv).
//
//   bmpc_fuzz_seeds <folder>   (creates <folder>/checkpoint and <folder>/metrics)

#include <cstdio>
#include <exception>
#include <fstream>
#include <iterator>

#include "fuzz/fuzz_agent.hpp"

int main(int argc, char** argv) {
  if (argc != 2) {
    std::fprintf(stderr, "usage: %s <folder>\n", argv[0]);
    return 2;
  }
  try {
    namespace fs = std::filesystem;
    const fs::path out = argv[1];
    fs::create_directories(out / "checkpoint");
    fs::create_directories(out / "metrics");
    fuzz::FuzzAgent agent(fuzz::config(), fuzz::kSteps);
    bmpc::PointMass env;
    bmpc::TrainerConfig run;
    run.total_steps = fuzz::kSteps;
    run.eval_every = 100;
    run.eval_episodes = 1;
    run.checkpoint_every = 100;
    run.output_dir = out / "run";
    bmpc::Trainer trainer(agent, env, env, run);
    trainer.run();
    fs::copy_file(trainer.checkpoint_path(), out / "checkpoint" / "with_buffer.bin", fs::copy_options::overwrite_existing);
    run.checkpoint_buffer = false;
    bmpc::save_training_checkpoint(agent, run, trainer.state(), out / "checkpoint" / "without_buffer.bin");
    fs::copy_file(trainer.policy_path(), out / "checkpoint" / "policy.bin", fs::copy_options::overwrite_existing);

    std::ifstream in(trainer.metrics_path(), std::ios::binary);
    const std::string csv{std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
    // The size the checkpoint recorded, one a line earlier, and one past the end.
    const std::int64_t recorded = trainer.state().metrics_bytes;
    const std::int64_t sizes[] = {recorded, static_cast<std::int64_t>(csv.rfind('\n', recorded - 2) + 1),
                                  static_cast<std::int64_t>(csv.size()) + 10};
    for (const std::int64_t bytes : sizes) {
      std::ofstream seed(out / "metrics" / ("bytes_" + std::to_string(bytes) + ".bin"), std::ios::binary);
      seed.write(reinterpret_cast<const char*>(&bytes), 8);
      seed << csv;
    }
    fs::remove_all(out / "run");
    return 0;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "error: %s\n", e.what());
    return 1;
  }
}
