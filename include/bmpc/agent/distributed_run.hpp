#pragma once
/// \file
/// \brief Training one agent across processes (docs/distributed.md), in one place: the
/// Trainer runs on a RunGroup, whose base is one process alone (every hook does nothing)
/// and whose DistributedRun is the ranks of a Communicator: rank 0's weights on every
/// rank at the start, the weight checks, the checkpoint every rank has on resume, the
/// previous checkpoint kept at every save, the evaluation episodes split and shared,
/// the stop agreed, and episodes that last as long on every rank (the ranks update in
/// lockstep, one update per step).

#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <span>
#include <string>
#include <string_view>
#include <type_traits>
#include <utility>
#include <vector>

#include "bmpc/agent/agent.hpp"
#include "bmpc/agent/checkpoint.hpp"
#include "bmpc/core/error.hpp"
#include "bmpc/distributed/communicator.hpp"
#include "bmpc/io/checkpoint.hpp"
#include "bmpc/io/file.hpp"
#include "bmpc/io/state.hpp"

namespace bmpc {

namespace detail {
// State visitors of training across processes: rank 0's trainable tensors to every rank,
// and a hash (the checkpoints' FNV-1a) of the trainable bytes.
struct BroadcastTrainable {
  Communicator& comm;
  template <typename T>
  void tensor(std::string_view, std::span<T> values, Check, Kind kind) {
    if constexpr (!std::is_const_v<T>) {
      if (kind == Kind::trainable) comm.broadcast(std::as_writable_bytes(values), 0);
    }
  }
  void generator(std::string_view, Rng&) noexcept {}
};
struct HashTrainable {
  std::uint64_t h = io::fnv1a({});
  template <typename T>
  void tensor(std::string_view, std::span<T> values, Check, Kind kind) noexcept {
    if (kind != Kind::trainable) return;
    h = io::fnv1a(std::string_view(reinterpret_cast<const char*>(values.data()), values.size_bytes()), h);
  }
  void generator(std::string_view, const Rng&) noexcept {}
};
}  // namespace detail

/// \brief Throws Error unless every rank of `comm` holds the same trainable state in
/// `agent` (a collective call).
template <Dims D>
void check_same_weights(const Agent<D>& agent, Communicator& comm) {
  if (comm.size() == 1) return;
  detail::HashTrainable hash;
  agent.model().visit_state(hash);
  agent.learner().visit_state(hash);
  // Each 32-bit half is exact in a double: the sum over the ranks is N times this
  // rank's halves exactly when every rank has them.
  const double mine[2] = {static_cast<double>(hash.h >> 32), static_cast<double>(hash.h & 0xffffffffull)};
  double sum[2] = {mine[0], mine[1]};
  comm.allreduce_sum(std::span<double>(sum, 2));
  const double n = comm.size();
  if (sum[0] != n * mine[0] || sum[1] != n * mine[1]) {
    throw Error("Agent: the weights of rank " + std::to_string(comm.rank()) + " differ from the other ranks' after update " +
                std::to_string(agent.total_updates()) + " (the ranks must run the same binary on the same kind of CPU)");
  }
}

/// \brief Makes `agent` train together with the other ranks of `comm` (not owned), a
/// collective call: the trainable state (weights, target, optimiser moments, scales)
/// becomes rank 0's on every rank, and every update is averaged over the ranks (the
/// learner's communicator). Each rank keeps its own buffer, planner and generators:
/// give the ranks different seeds.
template <Dims D>
void train_together(Agent<D>& agent, Communicator& comm) {
  agent.learner().set_communicator(comm);
  agent.model().visit_state(detail::BroadcastTrainable{comm});
  agent.learner().visit_state(detail::BroadcastTrainable{comm});
  agent.model().refresh_bf16();
  agent.keep_good_state();
  check_same_weights(agent, comm);
}

/// \brief The processes a Trainer's run is shared between. This base is one process
/// alone: every hook does nothing. DistributedRun overrides them for several.
template <Dims D>
class RunGroup {
 public:
  virtual ~RunGroup() = default;
  /// Processes training together (recorded in checkpoints, RunState::ranks).
  virtual int ranks() const noexcept { return 1; }
  /// The checkpoint file to resume from, given this process's `checkpoint`.
  virtual std::filesystem::path checkpoint_to_resume(const std::filesystem::path& checkpoint) { return checkpoint; }
  /// After the agent was loaded from a checkpoint.
  virtual void resumed(const Agent<D>&) {}
  /// Before `checkpoint` is written anew.
  virtual void before_save(const std::filesystem::path& /*checkpoint*/) {}
  /// After every update of the agent.
  virtual void updated(const Agent<D>&) {}
  /// Whether this process runs evaluation episode `e`.
  virtual bool runs_eval_episode(int /*e*/) const noexcept { return true; }
  /// Makes `returns` (two values per evaluation episode: its return and 1 when it
  /// counted; zeros for episodes run elsewhere) every process's.
  virtual void share_eval(std::span<double> /*returns*/) {}
  /// Whether the run stops, given whether this process would.
  virtual bool agree_stop(bool stop) { return stop; }
  /// A training episode ended after `steps` of `length` steps.
  virtual void episode_ended(long /*steps*/, long /*length*/) {}
  /// A training episode is about to be dropped for a non-finite `what` at `step`.
  virtual void dropping_episode(const char* /*what*/, long /*step*/) {}
};

/// \brief A run across the ranks of a Communicator (docs/distributed.md): build one on
/// every rank (a collective call: the ranks start from rank 0's weights) and give it to
/// the Trainer. Each rank keeps its own checkpoint folder; a rank that cannot drop an
/// episode or ends one early stops the run, since the ranks update in lockstep.
template <Dims D>
class DistributedRun final : public RunGroup<D> {
 public:
  /// Shares `agent`'s training with the other ranks of `comm` (both not owned; see
  /// train_together).
  DistributedRun(Agent<D>& agent, Communicator& comm) : comm_(comm) { train_together(agent, comm); }

  /// The communicator of the ranks.
  Communicator& communicator() const noexcept { return comm_; }

  /// The checkpoint kept from before the latest save across processes:
  /// `checkpoint.bin` -> `checkpoint.previous.bin`, in the same folder.
  static std::filesystem::path previous_checkpoint_path(const std::filesystem::path& checkpoint) {
    return checkpoint.parent_path() / (checkpoint.stem().string() + ".previous" + checkpoint.extension().string());
  }

  int ranks() const noexcept override { return comm_.size(); }

  /// A rank killed while the ranks were saving can leave the others one checkpoint
  /// ahead, so each rank also keeps its previous checkpoint, and all resume from the
  /// newest step that every rank has: the file of `checkpoint` or of its previous one
  /// (the ranks exchange their two steps, -1 for a missing previous file).
  std::filesystem::path checkpoint_to_resume(const std::filesystem::path& checkpoint) override {
    const std::filesystem::path previous = previous_checkpoint_path(checkpoint);
    const int ranks = comm_.size();
    std::vector<double> steps(2 * static_cast<std::size_t>(ranks), 0.0);
    const auto mine = 2 * static_cast<std::size_t>(comm_.rank());
    steps[mine] = static_cast<double>(read_run_state(io::CheckpointReader(checkpoint)).step);
    steps[mine + 1] = -1.0;
    if (std::filesystem::exists(previous)) {
      try {
        steps[mine + 1] = static_cast<double>(read_run_state(io::CheckpointReader(previous)).step);
      } catch (const CheckpointError&) {
        // an unreadable previous file is no candidate; the current one may still be agreed on
      }
    }
    comm_.allreduce_sum(std::span<double>(steps));
    const auto every_rank_has = [&](double step) {
      for (std::size_t r = 0; r < steps.size(); r += 2) {
        if (steps[r] != step && steps[r + 1] != step) return false;
      }
      return true;
    };
    double agreed = -1.0;
    for (const double step : steps) {
      if (step > agreed && every_rank_has(step)) agreed = step;
    }
    if (agreed < 0.0) {
      throw CheckpointError(checkpoint.string() + ": the ranks' checkpoints (and the ones kept before them) are of "
                            "different steps (this one: " + std::to_string(static_cast<long>(steps[mine])) +
                            "); they are not of one run");
    }
    return steps[mine] == agreed ? checkpoint : previous;
  }

  void resumed(const Agent<D>& agent) override { check_same_weights(agent, comm_); }

  void before_save(const std::filesystem::path& checkpoint) override {
    if (std::filesystem::exists(checkpoint)) io::keep_file_as(checkpoint, previous_checkpoint_path(checkpoint), "Trainer");
  }

  /// Every AgentConfig::weight_check_every updates: check_same_weights.
  void updated(const Agent<D>& agent) override {
    const long every = agent.config().weight_check_every;
    if (every > 0 && agent.total_updates() % every == 0) check_same_weights(agent, comm_);
  }

  /// Rank r runs episodes r, r + N, …
  bool runs_eval_episode(int e) const noexcept override { return e % comm_.size() == comm_.rank(); }

  void share_eval(std::span<double> returns) override { comm_.allreduce_sum(returns); }

  /// One rank's request stops all.
  bool agree_stop(bool stop) override {
    double any = stop ? 1.0 : 0.0;
    comm_.allreduce_sum(std::span<double>(&any, 1));
    return any > 0.0;
  }

  void episode_ended(long steps, long length) override {
    if (steps != length) {
      throw Error("Trainer: an episode ended after " + std::to_string(steps) + " of " + std::to_string(length) +
                  " steps; training across processes needs episodes that last episode_length steps");
    }
  }

  void dropping_episode(const char* what, long step) override {
    throw NumericError("Trainer: the environment returned a non-finite " + std::string(what) + " at step " +
                       std::to_string(step) + "; training across processes cannot drop an episode (the ranks update in lockstep)");
  }

 private:
  Communicator& comm_;
};

}  // namespace bmpc
