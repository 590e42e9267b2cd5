// bmpc-train: trains BMPC on a MuJoCo re-creation of a DeepMind Control task, with
// progress on the terminal, metrics.csv and periodic checkpoints in the output folder.

#include <cstdio>
#include <exception>
#include <memory>
#include <optional>

#ifdef BMPC_HAVE_MPI
#include <bmpc/distributed/mpi.hpp>
#endif

#include "dmc/task.hpp"
#include "programs/cli.hpp"

int main(int argc, char** argv) {
  programs::TrainOptions o;
  bool list = false;
  CLI::App app{"Trains a BMPC agent on a MuJoCo DeepMind Control task (500 agent steps per episode)."};
  programs::add_train_options(app, o, list);
  bool mpi = false;
  app.add_flag("--mpi", mpi,
               "train one agent across the processes of mpirun or srun (docs/distributed.md); each needs --threads "
               "cores");
  if (const int code = programs::parse_command_line(app, argc, argv); code >= 0) return code;
#ifdef BMPC_HAVE_MPI
  std::optional<bmpc::MpiSession> session;
  std::unique_ptr<bmpc::MpiCommunicator> comm;
  if (mpi) {
    try {
      session.emplace(argc, argv);
      comm = std::make_unique<bmpc::MpiCommunicator>();
    } catch (const std::exception& e) {
      std::fprintf(stderr, "error: %s\n", e.what());
      return programs::kExitError;
    }
    o.comm = comm.get();
  }
  // An error on one rank ends every rank: the others would wait for it forever.
  auto fail = [&](int code) {
    if (comm && comm->size() > 1) MPI_Abort(MPI_COMM_WORLD, code);
    return code;
  };
#else
  if (mpi) {
    std::fprintf(stderr, "error: this bmpc-train was built without MPI (Debian: apt-get install libopenmpi-dev, then "
                         "configure again)\n");
    return programs::kExitUsage;
  }
  auto fail = [](int code) { return code; };
#endif

  try {
    if (list) {
      for (const auto& name : dmc::task_names()) {
        const auto info = dmc::task_info(name);
        std::printf("%-18s obs %2d  action %d  presets:", name.c_str(), info.obs_dim, info.action_dim);
        for (const auto& i : programs::instances()) {
          if (i.dims.obs == info.obs_dim && i.dims.action == info.action_dim && i.dims == bmpc::recipe_dims(i.base, bmpc::Recipe::bmpc)) {
            std::printf(" %s", i.preset);
          }
        }
        std::printf("\n");
      }
      return 0;
    }
    // A configuration that is not valid (a value, a combination, a task, preset or
    // recipe that is unknown or not compiled) is a usage error, found before anything starts.
    const programs::Instance* instance = nullptr;
    try {
      programs::resolve_run(app, o);
      (void)o.agent.resolved(o.trainer.total_steps);
      o.trainer.validate();
      instance = &programs::find_instance(o.task, o.preset, o.agent.recipe);
    } catch (const std::exception& e) {
      std::fprintf(stderr, "error: %s\n", e.what());
      return programs::kExitUsage;
    }
    if (o.out.empty()) {
      o.out = "out/" + o.task + "-" + o.recipe + "-" + o.preset + "-s" + std::to_string(o.seed);  // as sweep.sh
    }
    return instance->train(o);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "error: %s\n", e.what());
    return fail(programs::kExitError);
  }
}
