#pragma once
/// \file
/// \brief `Agent<D>`: the learner (with its model), the planner and the replay buffer,
/// with acting (planner, network policy or random), the update with lazy reanalyze,
/// the last good state, and the agent's checkpoint sections (docs/algorithm.md §2–§6).
/// It knows no environment type: the Trainer brings one.

#include <Eigen/Core>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <limits>
#include <memory>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <type_traits>
#include <utility>

#include "bmpc/agent/config.hpp"
#include "bmpc/buffer/replay_buffer.hpp"
#include "bmpc/core/dims.hpp"
#include "bmpc/core/error.hpp"
#include "bmpc/distributed/communicator.hpp"
#include "bmpc/distributed/thread_pool.hpp"
#include "bmpc/env/environment.hpp"
#include "bmpc/io/checkpoint.hpp"
#include "bmpc/io/config_text.hpp"
#include "bmpc/io/state.hpp"
#include "bmpc/math/random.hpp"
#include "bmpc/learn/learner.hpp"
#include "bmpc/model/model.hpp"
#include "bmpc/planning/mppi.hpp"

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

/// \brief How act() chooses an action.
struct ActOptions {
  ActingPolicy policy = ActingPolicy::planner;  ///< who chooses
  bool first_step = false;                      ///< the episode's first step (no warm start)
  Noise noise = Noise::explore;                 ///< Noise::none: planner a = a*, network a = tanh(μ)
  std::chrono::nanoseconds budget{0};           ///< planner time budget (PlanOptions::budget); 0: none
};

/// \brief A BMPC agent with sizes `D`.
/// \tparam D the sizes, e.g. Preset1M<24, 6>
template <Dims D>
class Agent {
 public:
  using Model = bmpc::Model<D, float>;            ///< the inference model
  using Learner = bmpc::Learner<D, float>;        ///< what trains it
  using Planner = Mppi<Model>;                    ///< the MPPI planner over the model
  using Buffer = ReplayBuffer<D.obs, D.action>;   ///< the replay buffer
  using Obs = Observation<D.obs>;                 ///< one observation
  using Action = ActionVector<D.action>;          ///< one action, in [-1, 1]
  using Index = nn::Index;                        ///< sizes and column indices
  static constexpr Dims dims = D;                 ///< the sizes

  /// What act() chose and, for planner actions, the plan's expert distribution.
  struct Decision {
    Action action;       ///< the action to take, in [-1, 1]
    Action mean;         ///< a* (NaN unless planned)
    Action std;          ///< σ₀ (NaN unless planned)
    float value = 0;     ///< G* (NaN unless planned)
    int iterations = 0;  ///< MPPI iterations run (0 unless planned)
  };

  /// Builds an agent for a run of `total_steps` (sizes the buffer; see AgentConfig),
  /// planning on the calling thread alone.
  Agent(const AgentConfig& config, long total_steps) : Agent(config, total_steps, nullptr) {}

  /// Builds an agent whose planner and learner run on `pool`, which must outlive it.
  Agent(const AgentConfig& config, long total_steps, ThreadPool& pool) : Agent(config, total_steps, &pool) {}

  Agent(const Agent&) = delete;
  Agent& operator=(const Agent&) = delete;

  /// The resolved configuration (see AgentConfig::resolved).
  const AgentConfig& config() const noexcept { return config_; }
  /// The inference model.
  Model& model() noexcept { return learner_.model(); }
  /// The inference model.
  const Model& model() const noexcept { return learner_.model(); }
  /// The learner.
  Learner& learner() noexcept { return learner_; }
  /// The learner.
  const Learner& learner() const noexcept { return learner_; }
  /// The planner.
  Planner& planner() noexcept { return planner_; }
  /// The planner.
  const Planner& planner() const noexcept { return planner_; }
  /// The replay buffer.
  Buffer& buffer() noexcept { return buffer_; }
  /// The replay buffer.
  const Buffer& buffer() const noexcept { return buffer_; }
  /// The threads the planner and the learner run on.
  ThreadPool& pool() noexcept { return *pool_; }
  /// The agent's generator: batch sampling, network-policy noise and random actions.
  Rng& rng() noexcept { return rng_; }
  /// Non-pretraining updates so far (the reanalysis clock).
  long updates() const noexcept { return static_cast<long>(counters_[0]); }
  /// All updates so far, pretraining included.
  long total_updates() const noexcept { return static_cast<long>(counters_[1]); }
  /// Reanalyses run so far.
  long reanalyses() const noexcept { return static_cast<long>(counters_[2]); }
  /// Updates whose model or policy step was skipped for a non-finite loss or gradient.
  long skipped_updates() const noexcept { return static_cast<long>(counters_[3]); }
  /// Times non-finite weights were found and the last good state was restored.
  long restored_weights() const noexcept { return static_cast<long>(counters_[4]); }

  /// The agent's state (docs/design.md, "State"): the model's, the learner's, the
  /// planner's, then its own counters and generator. The replay buffer writes its own
  /// sections (ReplayBuffer::write_sections).
  template <typename V>
  void visit_state(V&& v) {
    visit_state_of(*this, v);
  }
  /// The agent's state, read only.
  template <typename V>
  void visit_state(V&& v) const {
    visit_state_of(*this, v);
  }

  /// Whether every trainable value (parameters, target, optimiser moments, running
  /// scale) is finite.
  bool weights_finite() const noexcept { return state::all_finite(model(), learner_); }
  /// Copies the trainable state as the state to fall back on, if it is finite (returns
  /// whether it was). Done at construction, at every episode end and after a checkpoint
  /// load; no allocation after the first.
  bool keep_good_state() {
    if (!weights_finite()) return false;
    good_.capture(model(), learner_);
    return true;
  }

  /// Chooses an action for `obs`. A non-finite action restores the last good weights
  /// (if they had gone non-finite) and chooses again. Throws NumericError for a
  /// non-finite observation, or when no finite action comes out. Allocates nothing.
  const Decision& act(const Obs& obs, const ActOptions& options = {}) {
    if (!obs.allFinite()) throw NumericError("Agent::act: the observation is not finite");
    choose(obs, options);
    // A non-finite action from a finite observation means non-finite weights: fall back
    // on the last good state and choose again.
    if (!decision_.action.allFinite()) {
      if (!restore_if_corrupt()) throw NumericError("Agent::act: the chosen action is not finite");
      planner_.reset();  // the failed plan left a non-finite warm start
      ActOptions again = options;
      again.first_step = true;
      choose(obs, again);
      if (!decision_.action.allFinite()) throw NumericError("Agent::act: the chosen action is not finite");
    }
    return decision_;
  }

  /// Stores a finished episode in the replay buffer, then check_weights().
  void add_episode(const Episode<D.obs, D.action>& episode) {
    buffer_.add(episode);
    check_weights();
  }

  /// At an episode end (stored or dropped): keeps the current weights as the good state
  /// if they are finite, otherwise restores the last good one (counted).
  void check_weights() {
    if (!keep_good_state()) restore_if_corrupt();
  }

  /// Whether the plans' expert distributions are stored and reanalysed: only when some
  /// policy imitates the planner (docs/recipes.md §2).
  bool stores_plans() const noexcept { return learner_.imitates(); }

  /// One update on a sampled batch (docs/algorithm.md §3–§5). Pretraining: no imitation
  /// step (max-Q policies do step) and no reanalysis, and the reanalysis clock does not
  /// advance. A non-finite loss
  /// or gradient skips the step (counted); if the weights themselves are not finite, the
  /// last good state is restored (counted in restored_weights()).
  UpdateInfo<float> update(UpdatePhase phase = UpdatePhase::training) {
    const bool pretrain = phase == UpdatePhase::pretraining;
    buffer_.sample(config_.planner.horizon, config_.batch_size, rng_, batch_, records_);
    if (!pretrain) {
      ++counters_[0];
      if (stores_plans() && config_.reanalyze_batch_size > 0 && counters_[0] % config_.reanalyze_interval == 0) {
        reanalyze();
      }
    }
    ++counters_[1];
    const UpdateInfo<float> info = learner_.update(batch_, phase);
    if (info.skipped || info.policy_skipped) {
      ++counters_[3];
      restore_if_corrupt();
    }
    if (config_.weight_check_every > 0 && counters_[1] % config_.weight_check_every == 0) check_same_weights();
    return info;
  }

  /// \brief Trains together with the other ranks of `comm` (not owned; docs/distributed.md),
  /// a collective call: the trainable state (weights, target, optimiser moments, scales)
  /// becomes rank 0's on every rank, and every update is averaged over the ranks. Each
  /// rank keeps its own buffer, planner and generators: give the ranks different seeds.
  void set_communicator(Communicator& comm) {
    learner_.set_communicator(comm);
    learner_.model().visit_state(detail::BroadcastTrainable{comm});
    learner_.visit_state(detail::BroadcastTrainable{comm});
    keep_good_state();
    check_same_weights();
  }

  /// \brief Throws Error unless every rank of the communicator holds the same trainable
  /// state (a collective call; update() makes it every weight_check_every updates).
  void check_same_weights() {
    Communicator& comm = learner_.communicator();
    if (comm.size() == 1) return;
    detail::HashTrainable hash;
    std::as_const(learner_.model()).visit_state(hash);
    std::as_const(learner_).visit_state(hash);
    // Each 32-bit half is exact in a double: the sum over the ranks is N times this
    // rank's halves exactly when every rank has them.
    const double mine[2] = {static_cast<double>(hash.h >> 32), static_cast<double>(hash.h & 0xffffffffull)};
    double sum[2] = {mine[0], mine[1]};
    comm.allreduce_sum(std::span<double>(sum, 2));
    const double n = comm.size();
    if (sum[0] != n * mine[0] || sum[1] != n * mine[1]) {
      throw Error("Agent: the weights of rank " + std::to_string(comm.rank()) + " differ from the other ranks' after update " +
                  std::to_string(total_updates()) + " (the ranks must run the same binary on the same kind of CPU)");
    }
  }

  /// The last sampled batch.
  const TrainingBatch<D, float>& last_batch() const noexcept { return batch_; }
  /// Ring positions of the last batch's records: (H + 1) × batch, column b for sequence b.
  const Eigen::Matrix<Index, Eigen::Dynamic, Eigen::Dynamic>& last_records() const noexcept { return records_; }

  // ---------------------------------------------------------------- checkpoints

  /// Writes the agent's sections into `out`: its configuration ("config.agent"), its
  /// state and, with `with_buffer`, the replay buffer's.
  void write_sections(io::CheckpointWriter& out, bool with_buffer) const {
    out.add_text("config.agent", io::config_to_text(config_));
    io::write_state(out, *this);
    if (with_buffer) buffer_.write_sections(out);
  }

  /// What a validated file will change in the agent (see check_sections).
  struct Staged {
    std::optional<Buffer> buffer;  ///< the stored replay buffer, resized to this agent's capacity
  };

  /// \brief Validates the agent's sections of `in` without changing anything: the sizes,
  /// the stored model settings (they must equal this agent's: the weights mean nothing
  /// under others), every state entry and the replay buffer. Throws CheckpointError
  /// naming the file and the reason.
  Staged check_sections(const io::CheckpointReader& in) const {
    in.require_layout(D, sizeof(float));
    require_same_model(in, "config.agent", config_);
    io::check_state(in, *this);
    return Staged{Buffer::read_sections(in, buffer_.capacity())};
  }

  /// Applies sections validated by check_sections (cannot fail). The warm start, the
  /// generators and the counters are the file's; so is the buffer when it has one.
  void apply_sections(const io::CheckpointReader& in, Staged&& staged) {
    io::read_state(in, *this);
    if (staged.buffer) buffer_ = std::move(*staged.buffer);
    keep_good_state();
  }

  /// Throws CheckpointError unless the recipe and the model settings stored in section
  /// `section` of `in` equal `expected`'s (the first differing line is named).
  static void require_same_model(const io::CheckpointReader& in, std::string_view section,
                                 const AgentConfig& expected) {
    AgentConfig stored;
    try {
      io::config_from_text(in.section(section), stored, "section '" + std::string(section) + "'");
    } catch (const ConfigError& e) {
      in.fail(e.what());
    }
    if (stored.recipe != expected.recipe) {
      in.fail(std::string("it was trained with the recipe ") + names(stored.recipe)[static_cast<int>(stored.recipe)] +
              ", this agent runs " + names(expected.recipe)[static_cast<int>(expected.recipe)]);
    }
    const std::string a = io::config_to_text(stored.model), b = io::config_to_text(expected.model);
    if (a == b) return;
    std::size_t at = 0;
    while (at < a.size() && at < b.size() && a[at] == b[at]) ++at;
    const std::size_t line = a.rfind('\n', at) == std::string::npos ? 0 : a.rfind('\n', at) + 1;
    in.fail("its model settings differ from this agent's: model." + a.substr(line, a.find('\n', line) - line) +
            " in the file, model." + b.substr(line, b.find('\n', line) - line) + " here");
  }

 private:
  Agent(const AgentConfig& config, long total_steps, ThreadPool* pool)
      : config_(config.resolved(total_steps)),
        own_pool_(pool == nullptr ? std::make_unique<ThreadPool>(1) : nullptr),
        pool_(pool == nullptr ? own_pool_.get() : pool),
        learner_(config_.model, config_.learner, config_.seed),
        planner_(learner_.model(), config_.planner, *pool_,
                 std::max<Index>(1, Index{config_.reanalyze_batch_size} * config_.reanalyze_horizon),
                 config_.seed + 1),
        buffer_(config_.buffer_capacity),
        rng_(config_.seed + 2),
        act_ws_(learner_.model().make_workspace(1)) {
    learner_.set_thread_pool(*pool_);
    keep_good_state();
  }

  template <typename Self, typename V>
  static void visit_state_of(Self& self, V& v) {
    self.learner_.model().visit_state(v);
    self.learner_.visit_state(v);
    self.planner_.visit_state(v);
    v.tensor("agent.counters", state::span(self.counters_), Check::count, Kind::bookkeeping);
    v.generator("agent.rng", self.rng_);
  }

  // Restores the last good state when the weights are not finite; returns whether it did.
  bool restore_if_corrupt() {
    if (weights_finite()) return false;
    good_.restore(model(), learner_);
    ++counters_[4];
    return true;
  }

  void choose(const Obs& obs, const ActOptions& options) {
    constexpr float nan = std::numeric_limits<float>::quiet_NaN();
    decision_.mean.setConstant(nan);
    decision_.std.setConstant(nan);
    decision_.value = nan;
    decision_.iterations = 0;
    switch (options.policy) {
      case ActingPolicy::planner: {
        const auto& plan = planner_.plan(
            model(), obs, PlanOptions{.first_step = options.first_step, .noise = options.noise, .budget = options.budget});
        decision_.action = plan.action;
        decision_.mean = plan.mean;
        decision_.std = plan.std;
        decision_.value = plan.value;
        decision_.iterations = plan.iterations;
        break;
      }
      case ActingPolicy::network: {
        model().encode(obs, act_z_, act_ws_);
        if (options.noise == Noise::none) {
          model().policy_mean(act_z_, act_a_, act_ws_);
        } else {
          rng_.fill_normal(act_eps_.data(), D.action);
          model().policy(act_z_, act_eps_, PolicyQuery{}, act_a_, act_ws_);
        }
        decision_.action = act_a_;
        break;
      }
      case ActingPolicy::random:
        for (int i = 0; i < D.action; ++i) decision_.action(i) = static_cast<float>(2.0 * rng_.uniform() - 1.0);
        break;
    }
  }

  // Re-plans o_0..o_{Hr-1} of the first sequences with the current model (batch plan:
  // no warm start, exploration bounds), writes each (a*, σ₀, G*) to the record of
  // o_{t+1}, and replaces those experts in the current batch (docs/algorithm.md §5).
  void reanalyze() {
    const Index r = config_.reanalyze_batch_size;
    const Index hr = config_.reanalyze_horizon;
    const Index b = batch_.size;
    const Index n = r * hr;
    reanalysis_obs_.resize(D.obs, n);
    for (Index t = 0; t < hr; ++t) {
      for (Index s = 0; s < r; ++s) reanalysis_obs_.col(t * r + s) = batch_.obs.col(t * b + s);
    }
    reanalysis_mean_.resize(D.action, n);
    reanalysis_std_.resize(D.action, n);
    reanalysis_value_.resize(1, n);
    planner_.plan_batch(model(), reanalysis_obs_, reanalysis_mean_, reanalysis_std_, reanalysis_value_);
    for (Index t = 0; t < hr; ++t) {
      for (Index s = 0; s < r; ++s) {
        const Index c = t * r + s;
        // Non-finite plans (weights gone bad, restored by this update) keep the stored expert.
        if (!reanalysis_mean_.col(c).allFinite() || !reanalysis_std_.col(c).allFinite() ||
            !std::isfinite(reanalysis_value_(0, c))) {
          continue;
        }
        buffer_.write_expert(records_(t + 1, s), reanalysis_mean_.col(c), reanalysis_std_.col(c),
                             reanalysis_value_(0, c));
        batch_.expert_mean.col(t * b + s) = reanalysis_mean_.col(c);
        batch_.expert_std.col(t * b + s) = reanalysis_std_.col(c);
      }
    }
    ++counters_[2];
  }

  AgentConfig config_;
  std::unique_ptr<ThreadPool> own_pool_;  // when the caller gave none
  ThreadPool* pool_;
  Learner learner_;
  Planner planner_;
  Buffer buffer_;
  Rng rng_;
  typename Model::Workspace act_ws_;
  nn::Batch<float, D.latent> act_z_ = nn::Batch<float, D.latent>(D.latent, 1);
  nn::Batch<float, D.action> act_a_ = nn::Batch<float, D.action>(D.action, 1);
  nn::Batch<float, D.action> act_eps_ = nn::Batch<float, D.action>(D.action, 1);
  Decision decision_;
  TrainingBatch<D, float> batch_;
  Eigen::Matrix<Index, Eigen::Dynamic, Eigen::Dynamic> records_;
  nn::Batch<float, D.obs> reanalysis_obs_;
  nn::Batch<float, D.action> reanalysis_mean_, reanalysis_std_;
  nn::Batch<float, 1> reanalysis_value_;
  state::Snapshot good_;  // the last good trainable state
  // updates, total updates, reanalyses, skipped updates, restored weights
  std::array<std::int64_t, 5> counters_{};
};

}  // namespace bmpc
