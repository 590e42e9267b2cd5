// The long-run check: trains the small point-mass agent with a small replay buffer until
// the buffer has been filled `laps` times over, with reanalysis writing back into it.
// At every episode start it checks the buffer's invariants (the ring bookkeeping is
// consistent, every stored record is usable, the buffer is full once it has wrapped)
// and after every lap it prints the process's resident memory; the run fails if memory
// grows by more than --max-growth-kib (1024) between the end of the first lap and the
// end of the last.
//
//   bmpc_long_run [--laps N] [--capacity RECORDS] [--threads T] [--max-growth-kib KIB]

#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <exception>
#include <fstream>
#include <string>

#include "reliability/support.hpp"

namespace {

using namespace reliability;

long resident_kib() {
  std::ifstream statm("/proc/self/statm");
  long pages_total = 0, pages_resident = 0;
  statm >> pages_total >> pages_resident;
  return pages_resident * (::sysconf(_SC_PAGESIZE) / 1024);
}

struct Checked;
using LongAgent = bmpc::Agent<kDims>;

// The point mass, checking the agent's buffer at every reset and printing a line each
// time another capacity's worth of records has been added.
struct Checked : bmpc::PointMass {
  LongAgent* agent = nullptr;
  long checks = 0, laps_done = 0, first_lap_kib = 0, last_kib = 0;
  bmpc::Observation<4> reset(std::uint64_t seed) {
    if (agent != nullptr) check();
    return PointMass::reset(seed);
  }
  void check() {
    auto& buffer = agent->buffer();
    const char* why = LongAgent::Buffer::invalid_state(buffer.state(), buffer.capacity());
    if (why == nullptr) why = buffer.invalid_records();
    const long added = static_cast<long>(buffer.episodes_added()) * 51;  // 50 steps + the reset record
    if (why == nullptr && added > buffer.capacity() && buffer.size() + 51 <= buffer.capacity()) {
      why = "the buffer has wrapped but is not full";
    }
    if (why != nullptr) {
      std::fprintf(stderr, "invariant broken after %ld records: %s\n", added, why);
      std::exit(1);
    }
    ++checks;
    if (added / buffer.capacity() > laps_done) {
      laps_done = added / buffer.capacity();
      last_kib = resident_kib();
      if (laps_done == 1) first_lap_kib = last_kib;
      std::printf("%4ld  %9ld  %8ld  %10ld  %12ld\n", laps_done, added, static_cast<long>(buffer.size()),
                  agent->reanalyses(), last_kib);
      std::fflush(stdout);
    }
  }
};

}  // namespace

int main(int argc, char** argv) {
  long laps = 5, capacity = 2000, max_growth_kib = 1024;
  int threads = 1;
  for (int i = 1; i + 1 < argc; i += 2) {
    if (std::strcmp(argv[i], "--laps") == 0) laps = std::atol(argv[i + 1]);
    else if (std::strcmp(argv[i], "--capacity") == 0) capacity = std::atol(argv[i + 1]);
    else if (std::strcmp(argv[i], "--threads") == 0) threads = std::atoi(argv[i + 1]);
    else if (std::strcmp(argv[i], "--max-growth-kib") == 0) max_growth_kib = std::atol(argv[i + 1]);
  }
  if (laps < 2 || capacity < 102 || threads < 1 || argc % 2 == 0) {
    std::fprintf(stderr, "usage: %s [--laps N>=2] [--capacity RECORDS>=102] [--threads T] [--max-growth-kib KIB]\n",
                 argv[0]);
    return 2;
  }
  try {
    bmpc::AgentConfig config = light_config();
    config.buffer_capacity = capacity;
    bmpc::ThreadPool pool(threads);
    LongAgent agent(config, laps * capacity, pool);  // the capacity is set: the run length does not size it
    Checked env;
    env.agent = &agent;
    // Enough steps for `laps` capacities of records, and one more episode to check the last.
    bmpc::TrainerConfig run = quiet_run(laps * capacity * 50 / 51 + 100);
    run.eval_episodes = 0;
    bmpc::Trainer trainer(agent, env, env, run);
    std::printf(" lap  records    stored  reanalyses  resident KiB\n");
    trainer.run();
    const long growth = env.last_kib - env.first_lap_kib;
    std::printf("%ld steps, %ld updates, %ld reanalyses, %ld buffer checks passed; resident memory %+ld KiB "
                "from lap 1 to lap %ld\n",
                static_cast<long>(trainer.state().step), agent.total_updates(), agent.reanalyses(), env.checks, growth,
                env.laps_done);
    if (env.laps_done < laps) {
      std::fprintf(stderr, "error: only %ld laps\n", env.laps_done);
      return 1;
    }
    if (growth > max_growth_kib) {
      std::fprintf(stderr, "error: resident memory grew by %ld KiB\n", growth);
      return 1;
    }
    return 0;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "error: %s\n", e.what());
    return 1;
  }
}
