// A training process for the kill test: trains the small point-mass agent into a
// folder, resuming from the folder's checkpoint when there is one, with a checkpoint
// at every episode end (so that kills often land inside a save); `online`: with the
// actor and the learner on threads of their own (Trainer::run_online).
//
//   bmpc_training_process <folder> <steps> <threads> [online]

#include <cstdio>
#include <cstdlib>
#include <exception>
#include <string>

#include "reliability/support.hpp"

int main(int argc, char** argv) {
  if (argc != 4 && !(argc == 5 && std::string(argv[4]) == "online")) {
    std::fprintf(stderr, "usage: %s <folder> <steps> <threads> [online]\n", argv[0]);
    return 2;
  }
  try {
    const std::filesystem::path out = argv[1];
    const long steps = std::atol(argv[2]);
    const int threads = std::atoi(argv[3]);
    using namespace reliability;
    bmpc::ThreadPool pool(threads);
    bmpc::Agent<kDims> agent(light_config(), steps, pool);
    bmpc::PointMass train_env, eval_env;
    bmpc::TrainerConfig run = quiet_run(steps, out);
    run.checkpoint_every = 1;
    bmpc::Trainer trainer(agent, train_env, eval_env, run);
    if (std::filesystem::exists(trainer.checkpoint_path())) trainer.resume(trainer.checkpoint_path());
    if (argc == 5) trainer.run_online(bmpc::OnlineConfig{}, bmpc::OnlineMode::threads);
    else trainer.run();
    return 0;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "error: %s\n", e.what());
    return 1;
  }
}
