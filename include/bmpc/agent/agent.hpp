#pragma once
/// \file
/// \brief `Agent<Env, Dims>`: the world model, the planner and the replay buffer, with
/// acting (planner, network policy or random), the update with lazy reanalyze, and the
/// episode bookkeeping (spec §2–§6).

#include <Eigen/Core>
#include <cmath>
#include <cstdint>
#include <string>

#include "bmpc/agent/config.hpp"
#include "bmpc/buffer/replay_buffer.hpp"
#include "bmpc/env/environment.hpp"
#include "bmpc/error.hpp"
#include "bmpc/math/random.hpp"
#include "bmpc/model/dims.hpp"
#include "bmpc/model/world_model.hpp"
#include "bmpc/planning/mppi.hpp"

namespace bmpc {

/// Who chooses the action.
enum class ActingPolicy {
  planner,  ///< MPPI with the policy prior (the MPC policy)
  network,  ///< the network policy alone
  random,   ///< uniform in [-1, 1] (the seed phase)
};

/// \brief A BMPC agent for environment type `Env`, with sizes `D`.
/// \tparam Env an Environment whose obs_dim and action_dim equal D.obs and D.action
/// \tparam D   the sizes, e.g. Preset1M<Env::obs_dim, Env::action_dim>
template <typename Env, Dims D>
class Agent {
  static_assert(check_environment<Env>());
  static_assert(!HasObservationSize<Env> || Env::obs_dim == D.obs,
                "bmpc::Agent: the environment's obs_dim differs from Dims::obs");
  static_assert(!HasActionSize<Env> || Env::action_dim == D.action,
                "bmpc::Agent: the environment's action_dim differs from Dims::action");

 public:
  using Model = WorldModel<D, float>;             ///< the world model
  using Planner = Mppi<Model>;                    ///< the MPPI planner over the model
  using Buffer = ReplayBuffer<D.obs, D.action>;   ///< the replay buffer
  using Obs = Observation<D.obs>;                 ///< one observation
  using Action = ActionVector<D.action>;          ///< one action, in [-1, 1]
  using Index = nn::Index;                        ///< sizes and column indices
  static constexpr Dims dims = D;                 ///< the sizes

  /// What act() chose and, for planner actions, the plan's expert distribution.
  struct Decision {
    Action action;     ///< the action to take, in [-1, 1]
    Action mean;       ///< a* (NaN unless planned)
    Action std;        ///< σ₀ (NaN unless planned)
    float value = 0;   ///< G* (NaN unless planned)
  };

  /// Builds an agent for a run of `total_steps` (sizes the buffer; see AgentConfig).
  Agent(const AgentConfig& config, long total_steps)
      : config_(config.resolved(total_steps)),
        model_(config_.model, config_.seed),
        planner_(model_, config_.planner,
                 std::max<Index>(1, Index{config_.reanalyze_batch_size} * config_.reanalyze_horizon),
                 config_.seed + 1),
        buffer_(config_.buffer_capacity),
        rng_(config_.seed + 2),
        act_ws_(model_.make_workspace(1)) {
    keep_good_state();
  }

  Agent(const Agent&) = delete;
  Agent& operator=(const Agent&) = delete;

  /// The resolved configuration (see AgentConfig::resolved).
  const AgentConfig& config() const noexcept { return config_; }
  /// The world model.
  Model& model() noexcept { return model_; }
  /// The world model.
  const Model& model() const noexcept { return model_; }
  /// The planner.
  Planner& planner() noexcept { return planner_; }
  /// The replay buffer.
  Buffer& buffer() noexcept { return buffer_; }
  /// The agent's generator: batch sampling, network-policy noise and random actions.
  Rng& rng() noexcept { return rng_; }
  /// Non-pretraining updates so far (the reanalysis clock).
  long updates() const noexcept { return updates_; }
  /// All updates so far, pretraining included.
  long total_updates() const noexcept { return total_updates_; }
  /// Reanalyses run so far.
  long reanalyses() const noexcept { return reanalyses_; }
  /// Updates whose model or policy step was skipped for a non-finite loss or gradient.
  long skipped_updates() const noexcept { return skipped_; }
  /// Times non-finite weights were found and the last good state was restored.
  long restored_weights() const noexcept { return restored_; }
  /// Sets restored_weights() (checkpoints).
  void set_restored_weights(long n) noexcept { restored_ = n; }

  /// Whether every parameter, target parameter, optimiser moment and the running scale
  /// is finite (one pass over the arenas).
  bool weights_finite() const {
    const auto& m = model_;
    auto adam_ok = [](const nn::AdamState<float>& a) { return a.exp_avg.allFinite() && a.exp_avg_sq.allFinite(); };
    return m.model_params().allFinite() && m.policy_params().allFinite() && m.target_value_params().allFinite() &&
           adam_ok(m.encoder_adam()) && adam_ok(m.rest_adam()) && adam_ok(m.policy_adam()) &&
           std::isfinite(m.scale().value());
  }
  /// Copies the networks, optimiser states and running scale as the state to fall back
  /// on, if they are finite (returns whether they were). Done at construction, at
  /// every add_episode() and by load_checkpoint(); no allocation after the first.
  bool keep_good_state() {
    if (!weights_finite()) return false;
    good_.model = model_.model_params();
    good_.policy = model_.policy_params();
    good_.target = model_.target_value_params();
    good_.adam[0] = model_.encoder_adam();
    good_.adam[1] = model_.rest_adam();
    good_.adam[2] = model_.policy_adam();
    good_.scale = model_.scale().value();
    return true;
  }
  /// Restores updates(), total_updates(), reanalyses() and skipped_updates() (checkpoints).
  void set_counters(long updates, long total, long reanalyses, long skipped) noexcept {
    updates_ = updates;
    total_updates_ = total;
    reanalyses_ = reanalyses;
    skipped_ = skipped;
  }

  /// Chooses an action for `obs`. `first_step`: the episode's first step (no warm
  /// start). `eval_mode`: no exploration noise (planner: a = a*; network: a = tanh μ).
  /// A non-finite action restores the last good weights (if they had gone non-finite)
  /// and chooses again. Throws NumericError for a non-finite observation, or when no
  /// finite action comes out. Allocates nothing.
  const Decision& act(const Obs& obs, bool first_step, bool eval_mode,
                      ActingPolicy policy = ActingPolicy::planner) {
    if (!obs.allFinite()) throw NumericError("Agent::act: the observation is not finite");
    choose(obs, first_step, eval_mode, policy);
    // A non-finite action from a finite observation means non-finite weights: fall back
    // on the last good state and choose again.
    if (!decision_.action.allFinite()) {
      if (!restore_if_corrupt()) throw NumericError("Agent::act: the chosen action is not finite");
      planner_.reset();  // the failed plan left a non-finite warm start
      choose(obs, true, eval_mode, policy);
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

  /// One update on a sampled batch (spec §3–§5). `pretrain`: no policy step and no
  /// reanalysis, and the reanalysis clock does not advance. A non-finite loss or
  /// gradient skips the step (counted); if the weights themselves are not finite, the
  /// last good state is restored (counted in restored_weights()).
  UpdateInfo<float> update(bool pretrain = false) {
    const int h = config_.model.horizon;
    buffer_.sample(h, config_.batch_size, rng_, batch_, records_);
    if (!pretrain) {
      ++updates_;
      if (config_.reanalyze_batch_size > 0 && updates_ % config_.reanalyze_interval == 0) reanalyze();
    }
    ++total_updates_;
    const UpdateInfo<float> info = model_.update(batch_, pretrain);
    if (info.skipped || (!pretrain && !info.policy_updated)) {
      ++skipped_;
      restore_if_corrupt();
    }
    return info;
  }

  /// The last sampled batch and its ring positions ((H + 1) × batch).
  const TrainingBatch<D, float>& last_batch() const noexcept { return batch_; }
  /// Ring positions of the last batch's records: (H + 1) × batch, column b for sequence b.
  const Eigen::Matrix<Index, Eigen::Dynamic, Eigen::Dynamic>& last_records() const noexcept { return records_; }

 private:
  // Restores the last good state when the weights are not finite; returns whether it did.
  bool restore_if_corrupt() {
    if (weights_finite()) return false;
    model_.model_params() = good_.model;
    model_.policy_params() = good_.policy;
    model_.target_value_params() = good_.target;
    model_.encoder_adam() = good_.adam[0];
    model_.rest_adam() = good_.adam[1];
    model_.policy_adam() = good_.adam[2];
    model_.scale().set_value(good_.scale);
    ++restored_;
    return true;
  }

  void choose(const Obs& obs, bool first_step, bool eval_mode, ActingPolicy policy) {
    constexpr float nan = std::numeric_limits<float>::quiet_NaN();
    decision_.mean.setConstant(nan);
    decision_.std.setConstant(nan);
    decision_.value = nan;
    switch (policy) {
      case ActingPolicy::planner: {
        const auto& plan = planner_.plan(model_, obs, first_step, eval_mode);
        decision_.action = plan.action;
        decision_.mean = plan.mean;
        decision_.std = plan.std;
        decision_.value = plan.value;
        break;
      }
      case ActingPolicy::network: {
        model_.encode(obs, act_z_, act_ws_);
        if (eval_mode) {
          model_.policy_mean(act_z_, act_a_, act_ws_);
        } else {
          rng_.fill_normal(act_eps_.data(), D.action);
          model_.policy(act_z_, act_eps_, config_.model.log_std, act_a_, act_ws_);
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
  // o_{t+1}, and replaces those experts in the current batch.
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
    planner_.plan_batch(model_, reanalysis_obs_, reanalysis_mean_, reanalysis_std_, reanalysis_value_);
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
    ++reanalyses_;
  }

  AgentConfig config_;
  Model model_;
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
  struct GoodState {
    nn::Arena<float> model, policy, target;
    nn::AdamState<float> adam[3];
    float scale = 1;
  } good_;
  long updates_ = 0, total_updates_ = 0, reanalyses_ = 0, skipped_ = 0, restored_ = 0;
};

}  // namespace bmpc
