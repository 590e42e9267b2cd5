#pragma once
/// \file
/// \brief MPPI planning with a policy prior (docs/algorithm.md §2), for one observation
/// (acting, with a warm start and an optional time budget) or a batch of observations
/// (reanalysis), multi-threaded over samples on a given ThreadPool and free of heap
/// allocation after construction.

#include <Eigen/Core>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <limits>
#include <numeric>
#include <vector>

#include "bmpc/core/error.hpp"
#include "bmpc/core/macros.hpp"
#include "bmpc/core/state_entry.hpp"
#include "bmpc/distributed/thread_pool.hpp"
#include "bmpc/math/random.hpp"
#include "bmpc/nn/tensor.hpp"
#include "bmpc/planning/config.hpp"
#include "bmpc/planning/model_concept.hpp"

namespace bmpc {

/// Gumbel-max sampling: the index i of max(log wᵢ + gᵢ), gᵢ = -log(-log uᵢ), which is
/// drawn with probability wᵢ / Σ w. Weights must be ≥ 0 with a positive sum.
template <typename S>
int gumbel_argmax(const S* weights, int n, Rng& rng) noexcept {
  int best = 0;
  double best_score = -std::numeric_limits<double>::infinity();
  for (int i = 0; i < n; ++i) {
    const double g = -std::log(-std::log(rng.uniform_open0() * (1.0 - 0x1.0p-53)));
    const double score = std::log(static_cast<double>(weights[i])) + g;
    if (score > best_score) {
      best_score = score;
      best = i;
    }
  }
  return best;
}

/// A clock for time budgets: nanoseconds since any fixed point.
using PlanClock = std::int64_t (*)() noexcept;

/// The default PlanClock: std::chrono::steady_clock.
inline std::int64_t steady_nanoseconds() noexcept {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(std::chrono::steady_clock::now().time_since_epoch())
      .count();
}

/// \brief MPPI with a policy prior over a PlanningModel.
///
/// Construction allocates everything for up to `max_observations` observations per
/// plan; plan() and plan_batch() then allocate nothing. The acting warm start (the
/// previous plan's mean, shifted by one step) is kept between plan() calls and never
/// touched by plan_batch(). For a given seed, thread count and number of iterations run,
/// results are bit-for-bit reproducible.
/// \tparam M the model planned through (bmpc::Model, or a hand-written one)
template <typename M>
class Mppi {
  static_assert(check_planning_model<M>());

 public:
  /// The model's scalar type.
  using S = typename M::Scalar;
  /// Index and size type (nn::Index).
  using Index = nn::Index;
  static constexpr int obs_dim = M::obs_dim;        ///< observation size of the model
  static constexpr int action_dim = M::action_dim;  ///< action size of the model
  static constexpr int latent_dim = M::latent_dim;  ///< latent size of the model

  /// One action, action_dim × 1.
  using Action = Eigen::Matrix<S, action_dim, 1>;
  /// A batch of `Rows` features × samples.
  template <int Rows>
  using Batch = nn::Batch<S, Rows>;

  /// The result of an acting plan.
  struct Plan {
    Action action;       ///< to apply: a* with Noise::none, else clamp(a* + σ₀ ε, -1, 1)
    Action mean;         ///< a*: first action of the elite drawn with probability w
    Action std;          ///< σ₀: the first step's σ, in [min_std, max_std]
    S value = 0;         ///< G*: that elite's estimated return
    int iterations = 0;  ///< MPPI iterations run (fewer than iterations() when a budget stopped them)
  };

  /// Validates `config` and allocates everything for up to `max_observations`
  /// observations per plan (workspaces from `model`), one worker per thread of `pool`,
  /// which must outlive the planner; `seed` seeds the planner's generator. Throws
  /// ConfigError on an invalid configuration, max_observations < 1, or policy
  /// trajectories for a model without `policy`.
  Mppi(const M& model, const MppiConfig& config, ThreadPool& pool, Index max_observations = 1,
       std::uint64_t seed = 0)
      : config_((config.validate(), config)),
        pool_(&pool),
        max_obs_(max_observations),
        horizon_(config.horizon),
        samples_(config.num_samples),
        pi_trajs_(config.num_pi_trajs),
        elites_(config.num_elites),
        iterations_(config.iterations_for(action_dim)),
        discount_(model.discount()),
        rng_(seed) {
    if (max_observations < 1) throw ConfigError("Mppi: max_observations must be at least 1");
    if (!HasPolicy<M> && pi_trajs_ > 0) {
      throw ConfigError("Mppi: the model has no policy(z, eps, PolicyQuery, a, ws); set num_pi_trajs = 0");
    }
    if (num_policies_of<M>() < 2 && (config.b_pi_trajs > 0 || config.terminal_policy != 0)) {
      throw ConfigError("Mppi: b_pi_trajs and terminal_policy need a model with two policies");
    }
    if (!(discount_ > 0.0 && discount_ <= 1.0)) throw ConfigError("Mppi: the model's discount must be in (0, 1]");
    const Index cols = max_obs_ * samples_;
    const Index pi_cols = max_obs_ * pi_trajs_;
    chunk_ = std::min<Index>(config.chunk_columns, std::max(cols, pi_cols));
    workers_.reserve(static_cast<std::size_t>(pool.size()));
    for (int k = 0; k < pool.size(); ++k) {
      workers_.push_back(Worker{model.make_workspace(chunk_), Rng(), Batch<action_dim>(action_dim, chunk_),
                                Batch<latent_dim>(latent_dim, chunk_), Batch<latent_dim>(latent_dim, chunk_),
                                Batch<action_dim>(action_dim, chunk_), Batch<1>(1, chunk_), Batch<1>(1, chunk_)});
    }
    z0_.resize(latent_dim, max_obs_);
    actions_.assign(static_cast<std::size_t>(horizon_), Batch<action_dim>(action_dim, cols));
    returns_.resize(1, cols);
    step_reward_.resize(1, cols);
    terminal_.resize(1, cols);
    mean_.resize(action_dim, horizon_ * max_obs_);
    std_.resize(action_dim, horizon_ * max_obs_);
    elite_index_.resize(static_cast<std::size_t>(cols));
    elite_weight_.resize(static_cast<std::size_t>(max_obs_ * elites_));
    out_mean_.resize(action_dim, max_obs_);
    out_std_.resize(action_dim, max_obs_);
    out_value_.resize(1, max_obs_);
    warm_mean_ = Batch<action_dim>::Zero(action_dim, horizon_);
  }

  /// The configuration given at construction.
  const MppiConfig& config() const noexcept { return config_; }
  /// MPPI iterations per plan without a budget, MppiConfig::iterations_for(action_dim).
  int iterations() const noexcept { return iterations_; }
  /// Threads planning runs on, the caller's included.
  int threads() const noexcept { return pool_->size(); }
  /// Replaces the clock that time budgets are measured with (tests use a fake one).
  void set_clock(PlanClock clock) noexcept { clock_ = clock; }

  /// Plans for one observation (obs_dim × 1) and returns the action to apply.
  const Plan& plan(const M& model, nn::ConstBatchRef<S, obs_dim> obs, const PlanOptions& options = {}) noexcept {
    BMPC_ASSERT(obs.cols() == 1, "Mppi::plan: one observation");
    const bool warm = !options.first_step && has_warm_start_ != 0;
    result_.iterations = plan_impl(model, obs, false, warm, options.budget.count());
    for (int i = 0; i < action_dim; ++i) {
      result_.mean(i) = out_mean_(i, 0);
      result_.std(i) = out_std_(i, 0);
      const S noise = options.noise == Noise::none ? S(0) : static_cast<S>(rng_.normal());
      result_.action(i) = std::clamp(out_mean_(i, 0) + out_std_(i, 0) * noise, S(-1), S(1));
    }
    result_.value = out_value_(0, 0);
    warm_mean_ = mean_.leftCols(horizon_);
    has_warm_start_ = 1;
    return result_;
  }

  /// Plans for n ≤ max_observations observations at once (reanalysis: no warm start,
  /// exploration bounds on the policy prior); writes each plan's (a*, σ₀, G*). The
  /// acting warm start is left as it was.
  void plan_batch(const M& model, nn::ConstBatchRef<S, obs_dim> obs, nn::BatchRef<S, action_dim> mean,
                  nn::BatchRef<S, action_dim> std, nn::BatchRef<S, 1> value) noexcept {
    const Index n = obs.cols();
    BMPC_ASSERT(n >= 1 && n <= max_obs_, "Mppi::plan_batch: 1 to max_observations observations");
    BMPC_ASSERT(mean.cols() == n && std.cols() == n && value.cols() == n,
                "Mppi::plan_batch: output sizes differ from the number of observations");
    plan_impl(model, obs, true, false, 0);
    mean = out_mean_.leftCols(n);
    std = out_std_.leftCols(n);
    value = out_value_.leftCols(n);
  }

  /// Forgets the warm start (the next plan() starts from mean 0).
  void reset() noexcept {
    warm_mean_.setZero();
    has_warm_start_ = 0;
  }

  /// Seeds the warm start with a mean sequence (action_dim × horizon), e.g. from
  /// another controller; the next plan() that is not a first step shifts it by one.
  void set_warm_start(const Batch<action_dim>& mean) {
    check_size("Mppi::set_warm_start columns", horizon_, mean.cols());
    warm_mean_ = mean;
    has_warm_start_ = 1;
  }

  /// The mean kept for the next warm start (action_dim × horizon).
  const Batch<action_dim>& warm_start() const noexcept { return warm_mean_; }
  /// Whether a warm start is kept (after a plan() or set_warm_start(), until reset()).
  bool has_warm_start() const noexcept { return has_warm_start_ != 0; }
  /// The planner's generator (every other stream is derived from it per plan).
  Rng& rng() noexcept { return rng_; }

  /// The planner's state (docs/design.md, "State"): its generator and warm start.
  template <typename V>
  void visit_state(V&& v) {
    visit_state_of(*this, v);
  }
  /// The planner's state, read only.
  template <typename V>
  void visit_state(V&& v) const {
    visit_state_of(*this, v);
  }

  // Inspection of the last plan (tests, diagnostics).
  /// Candidate actions at step t: action_dim × (observations · num_samples), observation o
  /// in columns o · num_samples …, its policy trajectories first.
  const Batch<action_dim>& candidates(int t) const noexcept { return actions_[static_cast<std::size_t>(t)]; }
  /// Estimated return of every candidate of the last iteration.
  const Batch<1>& returns() const noexcept { return returns_; }
  /// Final μ of observation o (action_dim × horizon).
  auto final_mean(Index o) const noexcept { return mean_.middleCols(o * horizon_, horizon_); }
  /// Final σ of observation o (action_dim × horizon).
  auto final_std(Index o) const noexcept { return std_.middleCols(o * horizon_, horizon_); }
  /// Sample indices of observation o, within its samples; the first num_elites are the elites.
  const int* elite_indices(Index o) const noexcept { return elite_index_.data() + o * samples_; }
  /// Normalised weights of observation o's elites, in the order of elite_indices(o).
  const S* elite_weights(Index o) const noexcept { return elite_weight_.data() + o * elites_; }

 private:
  struct Worker {
    typename M::Workspace ws;
    Rng rng;                      // this plan's stream of the worker (derived per plan)
    Batch<action_dim> eps;        // noise of one chunk
    Batch<latent_dim> z, z_next;  // latents of one chunk
    Batch<action_dim> actions;    // policy actions of one chunk
    Batch<1> alive, done;         // 1 until a predicted termination; the termination flags
  };

  template <typename Self, typename V>
  static void visit_state_of(Self& self, V& v) {
    v.generator("planner.rng", self.rng_);
    v.tensor("planner.warm_start", state::span(self.warm_mean_), Check::finite, Kind::bookkeeping);
    v.tensor("planner.has_warm_start", state::one(self.has_warm_start_), Check::flag, Kind::bookkeeping);
  }

  // [begin, end) of worker k's share of `total` columns.
  std::pair<Index, Index> share(int k, Index total) const noexcept {
    const Index t = pool_->size();
    return {total * k / t, total * (k + 1) / t};
  }

  // Returns the number of iterations run.
  int plan_impl(const M& model, nn::ConstBatchRef<S, obs_dim> obs, bool explore, bool warm,
                std::int64_t budget_ns) noexcept {
    const bool timed = budget_ns > 0;
    const std::int64_t start = timed ? clock_() : 0;
    const Index n = obs.cols();
    const Index cols = n * samples_;
    const Index h = horizon_;
    // Each worker's stream for this plan, derived from the planner's generator.
    for (auto& w : workers_) w.rng.seed(rng_());

    // 1. Encode, and 3. initialise μ (warm start: shifted previous mean) and σ.
    {
      auto encode = [&](int k) {
        const auto [b, e] = share(k, n);
        if (e > b) model.encode(obs.middleCols(b, e - b), z0_.middleCols(b, e - b), workers_[k].ws);
      };
      pool_->run(encode);
    }
    mean_.leftCols(h * n).setZero();
    std_.leftCols(h * n).setConstant(static_cast<S>(config_.max_std));
    if (warm) mean_.leftCols(h - 1) = warm_mean_.rightCols(h - 1);

    // 2. Policy trajectories, fixed in the first num_pi_trajs slots of each observation:
    //    policy A's, then policy B's last b_pi_trajs (two-policy models).
    if constexpr (HasPolicy<M>) {
      const Index b_slots = config_.b_pi_trajs;
      const Index slots[2][2] = {{0, pi_trajs_ - b_slots}, {pi_trajs_ - b_slots, b_slots}};
      for (int policy = 0; policy < 2; ++policy) {
        const Index first = slots[policy][0], count = slots[policy][1];
        if (count == 0 || n == 0) continue;
        auto rollout = [&](int k) {
          const auto [b, e] = share(k, n * count);
          for (Index cb = b; cb < e; cb += chunk_) {
            rollout_chunk(model, workers_[k], cb, std::min(e, cb + chunk_), first, count,
                          PolicyQuery{.policy = policy, .explore = explore});
          }
        };
        pool_->run(rollout);
      }
    }

    // 4. Iterations: sample, estimate returns, select elites, refit μ and σ.
    std::int64_t longest = 0;
    int iteration = 0;
    for (; iteration < iterations_; ++iteration) {
      std::int64_t begin = 0;
      if (timed) {
        begin = clock_();
        if (iteration > 0 && begin - start + longest > budget_ns) break;
      }
      // Draws that must be the same for every candidate of this iteration (an ensemble's pair).
      const std::uint64_t shared = rng_();
      auto evaluate = [&](int k) { evaluate_share(model, k, cols, shared); };
      pool_->run(evaluate);
      auto refit = [&](int k) {
        const auto [b, e] = share(k, n);
        for (Index o = b; o < e; ++o) refit_observation(o);
      };
      pool_->run(refit);
      if (timed) longest = std::max(longest, clock_() - begin);
    }

    // 5. Output: one elite drawn with probability w.
    for (Index o = 0; o < n; ++o) {
      const int pick = gumbel_argmax(elite_weight_.data() + o * elites_, elites_, rng_);
      const Index column = o * samples_ + elite_index_[static_cast<std::size_t>(o * samples_ + pick)];
      out_mean_.col(o) = actions_[0].col(column);
      out_std_.col(o) = std_.col(o * h);
      out_value_(0, o) = returns_(0, column);
    }
    return iteration;
  }

  // Policy-prior rollout of one policy's columns [b, e) (column c: observation c / count,
  // slot first + c % count).
  void rollout_chunk(const M& model, Worker& w, Index b, Index e, Index first, Index count,
                     PolicyQuery query) noexcept {
    const Index len = e - b;
    Batch<latent_dim>* z = &w.z;  // ping-pong between the worker's two latent buffers
    Batch<latent_dim>* z_next = &w.z_next;
    auto a = w.actions.leftCols(len);
    auto eps = w.eps.leftCols(len);
    for (Index c = b; c < e; ++c) z->col(c - b) = z0_.col(c / count);
    for (Index t = 0; t < horizon_; ++t) {
      w.rng.fill_normal(eps.data(), eps.size());
      model.policy(z->leftCols(len), eps, query, a, w.ws);
      auto& slot = actions_[static_cast<std::size_t>(t)];
      for (Index c = b; c < e; ++c) slot.col((c / count) * samples_ + first + c % count) = a.col(c - b);
      if (t + 1 < horizon_) {
        model.next(z->leftCols(len), a, z_next->leftCols(len), w.ws);
        std::swap(z, z_next);
      }
    }
  }

  // Samples the non-policy candidates of worker k's columns and estimates their returns
  // G = Σ_{t<H} γ^t r̂(z_t, a_t) + γ^H · V(z_H), chunk by chunk.
  void evaluate_share(const M& model, int k, Index cols, std::uint64_t shared) noexcept {
    const auto [b, e] = share(k, cols);
    for (Index cb = b; cb < e; cb += chunk_) {
      evaluate_chunk(model, workers_[k], cb, std::min(e, cb + chunk_), shared);
    }
  }

  void evaluate_chunk(const M& model, Worker& w, Index b, Index e, std::uint64_t shared) noexcept {
    const Index len = e - b;
    const S lo = S(-1), hi = S(1);
    auto eps = w.eps.leftCols(len);
    for (Index t = 0; t < horizon_; ++t) {
      w.rng.fill_normal(eps.data(), eps.size());
      auto& a = actions_[static_cast<std::size_t>(t)];
      for (Index c = b; c < e; ++c) {
        const Index o = c / samples_;
        if (c % samples_ < pi_trajs_) continue;
        a.col(c) = (mean_.col(o * horizon_ + t) + std_.col(o * horizon_ + t).cwiseProduct(eps.col(c - b)))
                       .cwiseMax(lo)
                       .cwiseMin(hi);
      }
    }
    Batch<latent_dim>* z = &w.z;
    Batch<latent_dim>* z_next = &w.z_next;
    for (Index c = b; c < e; ++c) z->col(c - b) = z0_.col(c / samples_);
    auto g = returns_.middleCols(b, len);
    auto r = step_reward_.middleCols(b, len);
    [[maybe_unused]] auto alive = w.alive.leftCols(len);
    [[maybe_unused]] auto done = w.done.leftCols(len);
    if constexpr (HasTermination<M>) alive.setOnes();
    g.setZero();
    double discount = 1.0;
    for (Index t = 0; t < horizon_; ++t) {
      const auto a = actions_[static_cast<std::size_t>(t)].middleCols(b, len);
      model.reward(z->leftCols(len), a, r, w.ws);
      if constexpr (HasTermination<M>) r.array() *= alive.array();
      g += static_cast<S>(discount) * r;
      model.next(z->leftCols(len), a, z_next->leftCols(len), w.ws);
      std::swap(z, z_next);
      if constexpr (HasTermination<M>) {
        // After a predicted termination, later rewards and the terminal value count 0.
        model.termination(z->leftCols(len), done, w.ws);
        alive.array() *= (done.array() <= S(0.5)).template cast<S>();
      }
      discount *= discount_;
    }
    auto v = terminal_.middleCols(b, len);
    Rng pair(shared);  // the same ensemble draws for every chunk of this iteration
    if constexpr (detail::HasActionValue<M>) {
      // Q(z_H, a_H) at a sample of the terminal policy (acting bounds, even in reanalysis).
      auto a_h = w.actions.leftCols(len);
      w.rng.fill_normal(eps.data(), eps.size());
      model.policy(z->leftCols(len), eps, PolicyQuery{.policy = config_.terminal_policy, .explore = false}, a_h,
                   w.ws);
      model.action_value(z->leftCols(len), a_h, v, w.ws, pair);
    } else {
      model.value(z->leftCols(len), v, w.ws, pair);
    }
    if constexpr (HasTermination<M>) v.array() *= alive.array();
    g += static_cast<S>(discount) * v;
    // torch.nan_to_num: NaN → 0, ±inf → ± the largest finite value.
    constexpr S big = std::numeric_limits<S>::max();
    for (Index j = 0; j < len; ++j) {
      S& x = g(0, j);
      if (std::isnan(x)) x = S(0);
      else if (x > big) x = big;
      else if (x < -big) x = -big;
    }
  }

  // Top num_elites returns of observation o, their weights, and the new μ and σ.
  void refit_observation(Index o) noexcept {
    int* index = elite_index_.data() + o * samples_;
    std::iota(index, index + samples_, 0);
    const S* g = returns_.data() + o * samples_;
    std::nth_element(index, index + (elites_ - 1), index + samples_,
                     [g](int a, int b) { return g[a] > g[b] || (g[a] == g[b] && a < b); });
    S best = g[index[0]];
    for (int i = 1; i < elites_; ++i) best = std::max(best, g[index[i]]);
    S* weight = elite_weight_.data() + o * elites_;
    S sum = 0;
    for (int i = 0; i < elites_; ++i) {
      weight[i] = std::exp(static_cast<S>(config_.temperature) * (g[index[i]] - best));
      sum += weight[i];
    }
    for (int i = 0; i < elites_; ++i) weight[i] /= sum;
    S total = 0;
    for (int i = 0; i < elites_; ++i) total += weight[i];
    const S denominator = total + S(1e-9);
    const S min_std = static_cast<S>(config_.min_std), max_std = static_cast<S>(config_.max_std);
    for (Index t = 0; t < horizon_; ++t) {
      const auto& a = actions_[static_cast<std::size_t>(t)];
      Action mu = Action::Zero();
      for (int i = 0; i < elites_; ++i) mu += weight[i] * a.col(o * samples_ + index[i]);
      mu /= denominator;
      Action var = Action::Zero();
      for (int i = 0; i < elites_; ++i) var += weight[i] * (a.col(o * samples_ + index[i]) - mu).cwiseAbs2();
      mean_.col(o * horizon_ + t) = mu;
      std_.col(o * horizon_ + t) = (var / denominator).cwiseSqrt().cwiseMax(min_std).cwiseMin(max_std);
    }
  }

  MppiConfig config_;
  ThreadPool* pool_;
  Index max_obs_;
  Index horizon_, samples_, pi_trajs_;
  int elites_;
  int iterations_;
  double discount_;
  Rng rng_;
  PlanClock clock_ = steady_nanoseconds;
  std::vector<Worker> workers_;

  Index chunk_ = 0;
  Batch<latent_dim> z0_;
  std::vector<Batch<action_dim>> actions_;
  Batch<1> returns_, step_reward_, terminal_;
  Batch<action_dim> mean_, std_;          // column o · H + t
  std::vector<int> elite_index_;          // num_samples per observation, elites first
  std::vector<S> elite_weight_;           // num_elites per observation
  Batch<action_dim> out_mean_, out_std_;
  Batch<1> out_value_;
  Batch<action_dim> warm_mean_;
  std::int64_t has_warm_start_ = 0;  // 0 or 1 (a state entry)
  Plan result_;
};

}  // namespace bmpc
