#pragma once
/// \file
/// \brief `Agent<D>`: the learner (with its model), the planner and the replay buffer.
/// It acts (planner, network policy or random), observes (records a transition or an
/// episode into the buffer) and updates (with lazy reanalyze), keeping the last good
/// state and its checkpoint sections (docs/algorithm.md §2–§6). It knows no environment
/// type and no other process: evaluation, checkpoint files and training across
/// processes are free functions over it (evaluation.hpp, checkpoint.hpp,
/// distributed_run.hpp).

#include <Eigen/Core>
#include <array>
#include <chrono>
#include <cstddef>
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
#include "bmpc/distributed/thread_pool.hpp"
#include "bmpc/env/environment.hpp"
#include "bmpc/io/checkpoint.hpp"
#include "bmpc/io/config_text.hpp"
#include "bmpc/io/state.hpp"
#include "bmpc/learn/learner.hpp"
#include "bmpc/math/random.hpp"
#include "bmpc/model/model.hpp"
#include "bmpc/planning/mppi.hpp"

namespace bmpc {

/// \brief How act() chooses an action.
struct ActOptions {
  ActingPolicy policy = ActingPolicy::planner;  ///< who chooses
  bool first_step = false;                      ///< the episode's first step (no warm start)
  Noise noise = Noise::explore;                 ///< Noise::none: planner a = a*, network a = tanh(μ)
  std::chrono::nanoseconds budget{0};           ///< planner time budget (PlanOptions::budget); 0: none
};

/// \brief Chooses an action for one observation with a model, a planner over it and a
/// generator: the planner's plan, the network policy's action or a uniform random one
/// (ActOptions), into a Plan whose mean, std and value are NaN unless the planner chose.
/// The Agent acts through one, and so does the online Actor (bmpc/agent/actor.hpp) on
/// its weight snapshot. Its scratch is allocated once; choose() allocates nothing.
template <Dims D>
class Chooser {
 public:
  using Model = bmpc::Model<D, float>;  ///< the inference model
  using Planner = Mppi<Model>;          ///< the planner over it
  using Decision = typename Planner::Plan;  ///< what was chosen

  /// Scratch for `model`'s network-policy calls.
  explicit Chooser(const Model& model) : ws_(model.make_workspace(1)) {}

  /// Chooses for `obs` (finite) into `out`.
  void choose(const Model& model, Planner& planner, Rng& rng, const Observation<D.obs>& obs,
              const ActOptions& options, Decision& out) noexcept {
    constexpr float nan = std::numeric_limits<float>::quiet_NaN();
    out.mean.setConstant(nan);
    out.std.setConstant(nan);
    out.value = nan;
    out.iterations = 0;
    switch (options.policy) {
      case ActingPolicy::planner: {
        out = planner.plan(model, obs,
                           PlanOptions{.first_step = options.first_step, .noise = options.noise, .budget = options.budget});
        break;
      }
      case ActingPolicy::network: {
        model.encode(obs, z_, ws_);
        if (options.noise == Noise::none) {
          model.policy_mean(z_, a_, ws_);
        } else {
          rng.fill_normal(eps_.data(), D.action);
          model.policy(z_, eps_, PolicyQuery{}, a_, ws_);
        }
        out.action = a_;
        break;
      }
      case ActingPolicy::random:
        for (int i = 0; i < D.action; ++i) out.action(i) = static_cast<float>(2.0 * rng.uniform() - 1.0);
        break;
    }
  }

 private:
  typename Model::Workspace ws_;
  nn::Batch<float, D.latent> z_ = nn::Batch<float, D.latent>(D.latent, 1);
  nn::Batch<float, D.action> a_ = nn::Batch<float, D.action>(D.action, 1);
  nn::Batch<float, D.action> eps_ = nn::Batch<float, D.action>(D.action, 1);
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

  /// What act() chose: the planner's Plan, whose mean a*, std σ₀ and value G* are NaN
  /// (and iterations 0) for network-policy and random actions.
  using Decision = typename Planner::Plan;
  using Episode = bmpc::Episode<D.obs, D.action>;  ///< one recorded episode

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
  long updates() const noexcept { return count(Counter::updates); }
  /// All updates so far, pretraining included.
  long total_updates() const noexcept { return count(Counter::total_updates); }
  /// Reanalyses run so far.
  long reanalyses() const noexcept { return count(Counter::reanalyses); }
  /// Updates whose model or policy step was skipped for a non-finite loss or gradient.
  long skipped_updates() const noexcept { return count(Counter::skipped_updates); }
  /// Times non-finite weights were found and the last good state was restored.
  long restored_weights() const noexcept { return count(Counter::restored_weights); }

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

  // ---------------------------------------------------------------- observing

  /// Starts recording an episode at its reset observation.
  void begin_episode(const Obs& first) { episode_.begin(first); }

  /// \brief Records the transition of the last act(): its action, then the reward and the
  /// observation it led to (`terminated`: a terminal state). The plan's expert (a*, σ₀,
  /// G*) is recorded when plans are stored (stores_plans()), NaN otherwise.
  void observe(const Obs& next, float reward, bool terminated) {
    if (stores_plans()) {
      episode_.append(next, decision_.action, reward, decision_.mean, decision_.std, decision_.value, terminated);
    } else {  // no policy imitates: nothing of the plan is stored (docs/recipes.md §3.8)
      episode_.append(next, decision_.action, reward, missing_, missing_, std::numeric_limits<float>::quiet_NaN(),
                      terminated);
    }
  }

  /// Stores the episode recorded since begin_episode() in the replay buffer, then check_weights().
  void end_episode() { observe(episode_); }

  /// Stores a finished episode in the replay buffer, then check_weights().
  void observe(const Episode& episode) {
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
      const long n = ++counter(Counter::updates);
      if (stores_plans() && config_.reanalyze_batch_size > 0 && n % config_.reanalyze_interval == 0) reanalyze();
    }
    ++counter(Counter::total_updates);
    const UpdateInfo<float> info = learner_.update(batch_, phase);
    bool restored = false;  // a restore converts the restored weights itself
    if (info.skipped || info.policy_skipped) {
      ++counter(Counter::skipped_updates);
      restored = restore_if_corrupt();
    }
    if (!restored) model().refresh_bf16();  // the plans' bf16 weights follow the update (nothing in fp32)
    return info;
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
    model().refresh_bf16();
    if (staged.buffer) buffer_ = std::move(*staged.buffer);
    keep_good_state();
  }

  /// Throws CheckpointError unless the recipe and the model settings stored in section
  /// `section` of `in` equal `expected`'s (the first differing field is named).
  static void require_same_model(const io::CheckpointReader& in, std::string_view section,
                                 const AgentConfig& expected) {
    const AgentConfig stored = io::read_config<AgentConfig>(in, section);
    if (stored.recipe != expected.recipe) {
      in.fail(std::string("it was trained with the recipe ") + names(stored.recipe)[static_cast<int>(stored.recipe)] +
              ", this agent runs " + names(expected.recipe)[static_cast<int>(expected.recipe)]);
    }
    const auto [file, here] = detail::first_difference(stored.model, expected.model);
    if (file.empty()) return;
    in.fail("its model settings differ from this agent's: model." + file + " in the file, model." + here + " here");
  }

 private:
  Agent(const AgentConfig& config, long total_steps, ThreadPool* pool)
      : config_(config.resolved(total_steps)),
        own_pool_(pool == nullptr ? std::make_unique<ThreadPool>(1) : nullptr),
        pool_(pool == nullptr ? own_pool_.get() : pool),
        learner_(config_.model, config_.learner, config_.seed),
        planner_(in_precision(learner_.model(), config_.precision), config_.planner, *pool_,
                 std::max<Index>(1, Index{config_.reanalyze_batch_size} * config_.reanalyze_horizon),
                 config_.seed + 1),
        buffer_(config_.buffer_capacity),
        rng_(config_.seed + 2),
        chooser_(learner_.model()) {
    learner_.set_thread_pool(*pool_);
    keep_good_state();
  }

  // The model set to compute in `precision` before the planner and the chooser make
  // their workspaces from it.
  static Model& in_precision(Model& model, nn::Precision precision) {
    model.set_precision(precision);
    return model;
  }

  template <typename Self, typename V>
  static void visit_state_of(Self& self, V& v) {
    self.learner_.model().visit_state(v);
    self.learner_.visit_state(v);
    self.planner_.visit_state(v);
    v.tensor("agent.counters", state::span(self.counters_), Check::count, Kind::bookkeeping);
    v.generator("agent.rng", self.rng_);
  }

  // The counters, in the order of their checkpoint entry "agent.counters".
  enum class Counter : std::size_t { updates, total_updates, reanalyses, skipped_updates, restored_weights, count };
  std::int64_t& counter(Counter c) noexcept { return counters_[static_cast<std::size_t>(c)]; }
  long count(Counter c) const noexcept { return static_cast<long>(counters_[static_cast<std::size_t>(c)]); }

  // Restores the last good state when the weights are not finite; returns whether it did.
  bool restore_if_corrupt() {
    if (weights_finite()) return false;
    good_.restore(model(), learner_);
    model().refresh_bf16();
    ++counter(Counter::restored_weights);
    return true;
  }

  void choose(const Obs& obs, const ActOptions& options) {
    chooser_.choose(model(), planner_, rng_, obs, options, decision_);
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
    ++counter(Counter::reanalyses);
  }

  AgentConfig config_;
  std::unique_ptr<ThreadPool> own_pool_;  // when the caller gave none
  ThreadPool* pool_;
  Learner learner_;
  Planner planner_;
  Buffer buffer_;
  Rng rng_;
  Chooser<D> chooser_;
  Decision decision_;
  Episode episode_;  // the episode being recorded (begin_episode, observe, end_episode)
  const Action missing_ = Action::Constant(std::numeric_limits<float>::quiet_NaN());
  TrainingBatch<D, float> batch_;
  Eigen::Matrix<Index, Eigen::Dynamic, Eigen::Dynamic> records_;
  nn::Batch<float, D.obs> reanalysis_obs_;
  nn::Batch<float, D.action> reanalysis_mean_, reanalysis_std_;
  nn::Batch<float, 1> reanalysis_value_;
  state::Snapshot good_;  // the last good trainable state
  std::array<std::int64_t, static_cast<std::size_t>(Counter::count)> counters_{};
};

}  // namespace bmpc
