// A training process killed with SIGKILL at random moments, and inside checkpoint
// saves, always leaves a loadable checkpoint, and resuming after every kill ends with
// the same metrics and checkpoint as a run that was never interrupted.

#include <catch2/catch.hpp>

#include <chrono>
#include <csignal>
#include <poll.h>
#include <random>
#include <sys/inotify.h>
#include <sys/wait.h>

#include "reliability/support.hpp"

using namespace bmpc;
using namespace reliability;
namespace fs = std::filesystem;

namespace {
constexpr long kSteps = 2000;
constexpr const char* kThreads = "2";

// `online`: the run's actor and learner on threads of their own (Trainer::run_online).
pid_t start_training(const fs::path& dir, bool online = false) {
  const std::string steps = std::to_string(kSteps);
  const pid_t pid = ::fork();
  if (pid == 0) {
    if (online) {
      ::execl(BMPC_TRAINING_PROCESS, BMPC_TRAINING_PROCESS, dir.c_str(), steps.c_str(), "1", "online", nullptr);
    } else {
      ::execl(BMPC_TRAINING_PROCESS, BMPC_TRAINING_PROCESS, dir.c_str(), steps.c_str(), kThreads, nullptr);
    }
    ::_exit(127);
  }
  return pid;
}

// Waits for the process; returns its exit code, or -signal when a signal ended it.
int wait_for(pid_t pid) {
  int status = 0;
  ::waitpid(pid, &status, 0);
  return WIFEXITED(status) ? WEXITSTATUS(status) : -WTERMSIG(status);
}

// Whether the process has ended (reaping it).
bool ended(pid_t pid, int& code) {
  int status = 0;
  if (::waitpid(pid, &status, WNOHANG) != pid) return false;
  code = WIFEXITED(status) ? WEXITSTATUS(status) : -WTERMSIG(status);
  return true;
}

// After a kill of the run in `run`: counts it (and whether it fell inside a save); the
// latest or the previous checkpoint, when there is one, loads and never goes back from
// `last_step`. Returns whether there was one.
bool after_kill(const fs::path& run, int& kills, int& inside_saves, std::int64_t& last_step) {
  ++kills;
  if (fs::exists(run / "checkpoint.bin.tmp")) ++inside_saves;
  if (!fs::exists(run / "checkpoint.bin")) return false;
  Agent<kDims> agent(light_config(), kSteps);
  const RunState at = load_training_checkpoint(agent, run / "checkpoint.bin");
  CHECK(at.step >= last_step);
  last_step = at.step;
  return true;
}

// Counts creations of checkpoint.bin.tmp in a folder (each save creates it anew).
class SaveWatch {
 public:
  explicit SaveWatch(const fs::path& dir) : fd_(::inotify_init1(IN_NONBLOCK)) {
    REQUIRE(fd_ >= 0);
    REQUIRE(::inotify_add_watch(fd_, dir.c_str(), IN_CREATE) >= 0);
  }
  ~SaveWatch() { ::close(fd_); }
  // Saves started since the last call, waiting up to `ms` milliseconds for one.
  int saves_started(int ms) {
    pollfd p{fd_, POLLIN, 0};
    if (::poll(&p, 1, ms) <= 0) return 0;
    alignas(inotify_event) char buf[4096];
    int n = 0;
    for (ssize_t len; (len = ::read(fd_, buf, sizeof(buf))) > 0;) {
      for (char* at = buf; at < buf + len;) {
        const auto* e = reinterpret_cast<const inotify_event*>(at);
        if (e->len > 0 && std::string(e->name) == "checkpoint.bin.tmp") ++n;
        at += sizeof(inotify_event) + e->len;
      }
    }
    return n;
  }

 private:
  int fd_;
};
}  // namespace

TEST_CASE("SIGKILL at random moments and inside saves never loses the checkpoint", "[reliability][kill]") {
  const fs::path dir = temp_dir("kill");
  const fs::path reference = dir / "reference", run = dir / "run";
  fs::create_directories(run);
  const auto t0 = std::chrono::steady_clock::now();
  REQUIRE(wait_for(start_training(reference)) == 0);
  // Random kills fall within the first tenth of a whole run's time, whatever the build's speed.
  const int run_ms = static_cast<int>(
      std::chrono::duration_cast<std::chrono::milliseconds>(std::chrono::steady_clock::now() - t0).count());

  std::mt19937 random(20261215);
  int kills = 0, inside_saves = 0, loads = 0;
  std::int64_t last_step = 0;
  int code = 0;
  bool finished = false;
  SaveWatch watch(run);
  for (int attempt = 0; attempt < 40; ++attempt) {
    watch.saves_started(0);  // forget earlier events
    const pid_t pid = start_training(run);
    if (attempt % 2 == 0) {
      // At a random moment: startup, resume, seed phase, training or a save.
      const int ms = std::uniform_int_distribution<int>(0, run_ms / 10)(random);
      for (int waited = 0; waited < ms && !(finished = ended(pid, code)); waited += 5) ::usleep(5000);
    } else {
      // As the n-th save starts writing its temporary file.
      const int n = std::uniform_int_distribution<int>(1, 2)(random);
      for (int seen = 0; seen < n && !(finished = ended(pid, code));) seen += watch.saves_started(5);
    }
    if (finished) {
      REQUIRE(code == 0);
      break;
    }
    ::kill(pid, SIGKILL);
    // The process may have finished between the last look and the kill.
    if ((code = wait_for(pid)) == 0) {
      finished = true;
      break;
    }
    REQUIRE(code == -SIGKILL);
    if (after_kill(run, kills, inside_saves, last_step)) ++loads;
  }
  // The last process runs to the end.
  if (!finished) REQUIRE(wait_for(start_training(run)) == 0);
  WARN("whole run " << run_ms << " ms; kills " << kills << " (inside a save: " << inside_saves << "), checkpoints loaded " << loads
                << ", last at step " << last_step);
  CHECK(kills >= 20);
  CHECK(inside_saves >= 5);
  CHECK(read_text(run / "metrics.csv") == read_text(reference / "metrics.csv"));
  const bool same_checkpoint = read_text(run / "checkpoint.bin") == read_text(reference / "checkpoint.bin");
  CHECK(same_checkpoint);
  fs::remove_all(dir);
}

TEST_CASE("SIGKILL of an online run, inside the learner's saves too, leaves a checkpoint that resumes", "[reliability][kill]") {
  // The learner thread writes the checkpoints while the actor acts; after every kill the
  // latest (or the previous) one loads, never goes back, and the resumed run finishes.
  const fs::path run = temp_dir("kill_online") / "run";
  fs::create_directories(run);
  std::mt19937 random(20261222);
  int kills = 0, inside_saves = 0;
  std::int64_t last_step = 0;
  SaveWatch watch(run);
  for (int attempt = 0; attempt < 12; ++attempt) {
    watch.saves_started(0);
    const pid_t pid = start_training(run, true);
    int code = 0;
    bool finished = false;
    const int n = std::uniform_int_distribution<int>(1, 3)(random);
    for (int seen = 0; seen < n && !(finished = ended(pid, code));) seen += watch.saves_started(5);
    if (!finished) {
      ::usleep(static_cast<useconds_t>(std::uniform_int_distribution<int>(0, 3000)(random)));
      ::kill(pid, SIGKILL);
      code = wait_for(pid);
    }
    if (code == 0) break;  // it finished before the kill
    REQUIRE(code == -SIGKILL);
    after_kill(run, kills, inside_saves, last_step);
  }
  REQUIRE(wait_for(start_training(run, true)) == 0);
  Agent<kDims> agent(light_config(), kSteps);
  CHECK(load_training_checkpoint(agent, run / "checkpoint.bin").step >= kSteps);
  WARN("online: kills " << kills << " (inside a save: " << inside_saves << "), last checkpoint before the end at step "
                        << last_step);
  CHECK(kills >= 6);
  fs::remove_all(run.parent_path());
}
