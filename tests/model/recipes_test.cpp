// The pieces the recipes add to the learner and the model (docs/recipes.md §5): the
// new losses against finite differences (the Q-ensemble value loss, the max-Q policy
// loss with TD-MPC2's entropy term, the termination loss), the scaled entropy's
// gradient identity, the member-pair semantics, and which calls run in training mode.

#include <catch2/catch.hpp>

#include <map>
#include <set>

#include "bmpc/learn.hpp"
#include "bmpc/model.hpp"
#include "bmpc/planning/mppi.hpp"
#include "support/finite_difference.hpp"

using namespace bmpc;
using Catch::Matchers::WithinAbs;
using Catch::Matchers::WithinRel;
using nn::Index;

// The file's own namespace: the folder's tests compile as one unity file.
namespace recipe_checks {

constexpr Dims kQ{.obs = 5, .action = 2, .latent = 16, .mlp = 12, .enc = 10, .num_q = 5,
                  .value = ValueInput::state_action};
constexpr Dims kV{.obs = 5, .action = 2, .latent = 16, .mlp = 12, .enc = 10};
using QLearner = Learner<kQ, double>;
using VLearner = Learner<kV, double>;

ModelConfig tdmpc2_model(bool episodic = false) {
  ModelConfig c;
  c.discount = 0.99;
  c.policy = PolicyHead{.kind = HeadKind::tdmpc2, .log_std = {-10.0, 2.0}, .explore_log_std = {-10.0, 2.0}};
  c.episodic = episodic;
  return c;
}

LearnerConfig tdmpc2_learner() {
  LearnerConfig c;
  c.value_dropout = 0.0;
  c.value_target = ValueTarget::q_min;
  c.objective = PolicyObjective::max_q;
  return c;
}

template <Dims D>
TrainingBatch<D, double> random_batch(int horizon, Index size, Rng& rng) {
  TrainingBatch<D, double> batch;
  batch.resize(horizon, size);
  test::fill_normal(batch.obs, rng);
  for (Index i = 0; i < batch.action.size(); ++i) {
    batch.action.data()[i] = 2.0 * rng.uniform() - 1.0;
    batch.expert_mean.data()[i] = 1.6 * rng.uniform() - 0.8;
    batch.expert_std.data()[i] = 0.1 + rng.uniform();
  }
  test::fill_normal(batch.reward, rng, 3.0);
  for (Index i = 0; i < batch.terminated.size(); ++i) batch.terminated.data()[i] = rng.uniform() < 0.3 ? 1.0 : 0.0;
  return batch;
}

void perturb(nn::Arena<double>& arena, Rng& rng, double std) {
  for (Index i = 0; i < arena.size(); ++i) arena[i] += std * rng.normal();
}

// Sets every member of an ensemble (online or target) to a constant output: the last
// layer's weight 0 and its bias peaked at bin `bins[q]`, so member q decodes to
// symexp(support[bins[q]]) whatever the input.
template <typename L>
std::array<double, 5> constant_members(L& learner, double* ensemble, const std::array<int, 5>& bins) {
  using Value = typename L::Value;
  const Index last = Value::offsets[2];
  std::array<double, 5> values{};
  for (int q = 0; q < 5; ++q) {
    double* p = ensemble + q * Value::param_count + last;
    std::fill(p, p + Value::template LayerAt<2>::param_count, 0.0);
    p[Value::template LayerAt<2>::weight_count + bins[static_cast<std::size_t>(q)]] = 60.0;  // bias
    Eigen::Matrix<double, 101, 1> logits = Eigen::Matrix<double, 101, 1>::Zero();
    logits(bins[static_cast<std::size_t>(q)]) = 60.0;
    values[static_cast<std::size_t>(q)] = learner.model().two_hot().decode(logits);
  }
  return values;
}

// The unordered pair {i, j} whose reduction `r` of `values` gives `x` (-1 when none does).
int pair_of(const std::array<double, 5>& values, double x, bool minimum) {
  int found = -1;
  for (int i = 0; i < 5; ++i) {
    for (int j = i + 1; j < 5; ++j) {
      const double v = minimum ? std::min(values[i], values[j]) : 0.5 * (values[i] + values[j]);
      if (std::abs(v - x) <= 1e-9 * std::max(1.0, std::abs(x))) found = found == -1 ? i * 5 + j : -2;
    }
  }
  return found;
}


TEST_CASE("the Q-ensemble value loss matches finite differences", "[recipes][gradient]") {
  const bool episodic = GENERATE(false, true);
  INFO("episodic " << episodic);
  QLearner learner(tdmpc2_model(episodic), tdmpc2_learner(), 3);
  Rng rng(17);
  perturb(learner.model().model_params(), rng, 0.3);
  perturb(learner.model().termination_params(), rng, 0.3);
  const auto batch = random_batch<kQ>(3, 5, rng);
  nn::Batch<double, 2> eps(2, 15);
  test::fill_normal(eps, rng);
  const MemberPair pair{1, 3};
  learner.compute_td_targets(batch, eps, &pair);  // the targets are constants of the loss
  learner.model_forward(batch);
  learner.model_backward(batch);
  const nn::Arena<double> analytic = learner.model_grads(), analytic_term = learner.termination_grads();
  auto loss = [&] { return learner.model_forward(batch).total; };
  using M = QLearner::ModelType;
  const std::pair<const char*, Index> groups[] = {
      {"encoder", M::encoder_offset}, {"dynamics", M::dynamics_offset}, {"reward", M::reward_offset},
      {"value.q0", M::value_offset}, {"value.q4", M::value_offset + 4 * M::Value::param_count}};
  const Index sizes[] = {M::Encoder::param_count, M::Dynamics::param_count, M::Reward::param_count,
                         M::Value::param_count, M::Value::param_count};
  for (std::size_t g = 0; g < 5; ++g) {
    INFO("group " << groups[g].first);
    const Eigen::VectorXd numeric =
        test::numerical_gradient(loss, learner.model().model_params().data() + groups[g].second, sizes[g]);
    const Eigen::VectorXd exact = analytic.segment(groups[g].second, sizes[g]);
    CHECK(exact.norm() > 0.0);
    CHECK(test::relative_error(exact, numeric) < 1e-6);
  }
  if (episodic) {
    INFO("termination head (binary cross-entropy against the stored flags)");
    const Eigen::VectorXd numeric = test::numerical_gradient(loss, learner.model().termination_params().data(),
                                                             learner.model().termination_params().size());
    CHECK(analytic_term.norm() > 0.0);
    CHECK(test::relative_error(Eigen::VectorXd(analytic_term), numeric) < 1e-6);
  }
}

TEST_CASE("the max-Q policy loss with TD-MPC2's entropy term matches finite differences", "[recipes][gradient]") {
  const HeadKind kind = GENERATE(HeadKind::tdmpc2, HeadKind::bmpc);
  INFO("head " << names(kind)[static_cast<int>(kind)]);
  ModelConfig model = tdmpc2_model();
  if (kind == HeadKind::bmpc) model.policy = PolicyHead{};
  QLearner learner(model, tdmpc2_learner(), 5);
  Rng rng(23);
  perturb(learner.model().model_params(), rng, 0.3);
  perturb(learner.model().policy_params(), rng, 0.3);
  const Index size = 6;
  nn::Batch<double, 16> zs(16, 4 * size);
  test::fill_normal(zs, rng);
  nn::Batch<double, 2> eps(2, 4 * size);
  test::fill_normal(eps, rng);
  learner.scale().set_value(1.7);  // held fixed: the scale carries no gradient
  const MemberPair pair{2, 0};
  learner.q_policy_forward(zs, eps, size, false, &pair);
  learner.q_policy_backward(size);
  const nn::Arena<double> analytic = learner.policy_grads();
  auto loss = [&] { return learner.q_policy_forward(zs, eps, size, false, &pair); };
  const Eigen::VectorXd numeric =
      test::numerical_gradient(loss, learner.model().policy_params().data(), QLearner::policy_param_count);
  CHECK(analytic.norm() > 0.0);
  CHECK(test::relative_error(analytic, numeric) < 1e-6);
  // Nothing reaches the Q ensemble or the world model.
  CHECK(learner.model_grads().isZero(0));
}

TEST_CASE("TD-MPC2's scaled entropy is a log-σ bonus: gradient A on log σ, 0 on μ_raw", "[recipes][math]") {
  constexpr int A = 3;
  Rng rng(7);
  for (int trial = 0; trial < 50; ++trial) {
    double mu[A], ls[A], e[A];
    for (int i = 0; i < A; ++i) {
      mu[i] = 2.0 * rng.uniform() - 1.0;
      ls[i] = -3.0 * rng.uniform();
      e[i] = rng.normal();
    }
    auto se = [&](const double* m, const double* l) {
      double lpg = 0, correction = 0;
      for (int i = 0; i < A; ++i) {
        lpg += policy_head::log_prob_term(e[i], l[i]);
        correction += policy_head::tanh_correction(std::tanh(m[i] + std::exp(l[i]) * e[i]));
      }
      return scaled_entropy(lpg + correction, lpg, A);
    };
    double lpc = 0;
    for (int i = 0; i < A; ++i) {
      lpc += policy_head::log_prob_term(e[i], ls[i]) +
             policy_head::tanh_correction(std::tanh(mu[i] + std::exp(ls[i]) * e[i]));
    }
    if (std::abs(lpc) < 1.0) continue;  // the ratio is singular at lpc = 0 (docs/recipes.md §6.3)
    for (int i = 0; i < A; ++i) {
      const double h = 1e-6;
      double lp[A], lm[A], mp[A], mm[A];
      std::copy(ls, ls + A, lp);
      std::copy(ls, ls + A, lm);
      std::copy(mu, mu + A, mp);
      std::copy(mu, mu + A, mm);
      lp[i] += h;
      lm[i] -= h;
      mp[i] += h;
      mm[i] -= h;
      const double d_log_std = (se(mu, lp) - se(mu, lm)) / (2 * h);
      const double d_mu = (se(mp, ls) - se(mm, ls)) / (2 * h);
      INFO("trial " << trial << " dimension " << i);
      CHECK_THAT(d_log_std, WithinRel(double(A), 1e-7));
      CHECK(std::abs(d_mu) <= 1e-7 * A);
    }
  }
}

TEST_CASE("member pairs: one pair per call, distinct, uniform; min on the target, avg online", "[recipes][pairs]") {
  // 10⁵ draws: each of the 10 unordered pairs with frequency 0.1 ± 0.005.
  Rng rng(11);
  std::map<int, int> counts;
  const int draws = 100000;
  for (int k = 0; k < draws; ++k) {
    const MemberPair p = draw_pair(5, rng);
    REQUIRE(p[0] != p[1]);
    ++counts[std::min(p[0], p[1]) * 5 + std::max(p[0], p[1])];
  }
  CHECK(counts.size() == 10);
  for (const auto& [pair, n] : counts) {
    INFO("pair " << pair / 5 << "," << pair % 5);
    CHECK_THAT(n / double(draws), WithinAbs(0.1, 0.005));
  }

  QLearner learner(tdmpc2_model(), tdmpc2_learner(), 2);
  const std::array<int, 5> online_bins{30, 40, 55, 62, 75}, target_bins{20, 45, 50, 66, 80};
  const auto online = constant_members(learner, learner.model().value_params(0), online_bins);
  const auto target = constant_members(learner, learner.target_value_params().data(), target_bins);
  Rng data(3);
  auto batch = random_batch<kQ>(3, 4, data);
  batch.reward.setZero();
  batch.terminated.setZero();
  nn::Batch<double, 2> eps(2, 12);

  SECTION("the value target reads the target view with min, one pair for every sample and step") {
    std::set<int> seen;
    for (int call = 0; call < 200; ++call) {
      test::fill_normal(eps, data);
      learner.compute_td_targets(batch, eps);
      const auto& y = learner.trace().td_targets;
      const MemberPair drawn = learner.trace().td_pair;
      REQUIRE(drawn[0] != drawn[1]);
      seen.insert(std::min(drawn[0], drawn[1]) * 5 + std::max(drawn[0], drawn[1]));
      const double expected = learner.model().discount() * std::min(target[static_cast<std::size_t>(drawn[0])],
                                                                    target[static_cast<std::size_t>(drawn[1])]);
      CHECK_THAT(y(0, 0), WithinRel(expected, 1e-12));
      CHECK((y.array() == y(0, 0)).all());
    }
    CHECK(seen.size() >= 8);  // pairs change between calls
  }
  SECTION("the policy step reads the online view with avg, one pair per call") {
    nn::Batch<double, 16> zs(16, 16);
    test::fill_normal(zs, data);
    nn::Batch<double, 2> pe(2, 16);
    for (int call = 0; call < 50; ++call) {
      test::fill_normal(pe, data);
      learner.q_policy_forward(zs, pe, 4, false);
      const auto& q = learner.trace().q;
      CHECK(pair_of(online, q(0, 0), false) >= 0);
      CHECK((q.array() == q(0, 0)).all());
    }
  }
  SECTION("the planner's terminal value: γ^H (c_i + c_j) / 2 of one online pair per iteration") {
    // Zero the reward head: r̂ = symexp(mean of the support) = 0.
    using M = QLearner::ModelType;
    const Index last = M::reward_offset + M::Reward::offsets[2];
    learner.model().model_params().segment(last, M::Reward::LayerAt<2>::param_count).setZero();
    ThreadPool pool(2);
    MppiConfig config;
    config.num_samples = 128;
    config.num_elites = 16;
    config.num_pi_trajs = 8;
    Mppi planner(learner.model(), config, pool, 1, 9);
    const double gh = std::pow(learner.model().discount(), config.horizon);
    std::set<int> seen;
    for (int plan = 0; plan < 40; ++plan) {
      nn::Batch<double, 5> obs(5, 1);
      test::fill_normal(obs, data);
      planner.plan(learner.model(), obs, {.first_step = true});
      const auto& g = planner.returns();
      const int p = pair_of(online, g(0, 0) / gh, false);
      REQUIRE(p >= 0);
      seen.insert(p);
      for (Index c = 0; c < g.cols(); ++c) REQUIRE_THAT(g(0, c), WithinRel(g(0, 0), 1e-12));
    }
    CHECK(seen.size() >= 6);
  }
}

TEST_CASE("dropout acts in the max-Q policy step, not in the value target or the planner", "[recipes][mode]") {
  LearnerConfig config = tdmpc2_learner();
  config.value_dropout = 0.3;
  QLearner learner(tdmpc2_model(), config, 4);
  Rng rng(5);
  perturb(learner.model().model_params(), rng, 0.3);
  learner.target_value_params() = learner.model().model_params().segment(
      QLearner::ModelType::value_offset, QLearner::ModelType::value_param_count);
  const MemberPair pair{0, 1};
  auto ws = learner.model().make_workspace(64);
  nn::Batch<double, 16> zs(16, 8);
  test::fill_normal(zs, rng);
  nn::Batch<double, 2> eps(2, 8);
  test::fill_normal(eps, rng);
  // The policy step: its Q differs from the same members evaluated without dropout.
  learner.q_policy_forward(zs, eps, 4, false, &pair);
  nn::Batch<double, 1> eval(1, 8);
  learner.model().ensemble_value(learner.model().value_params(0),
                                 learner.model().concat(zs, learner.trace().pi_action, ws), eval, ws, pair,
                                 Reduce::average);
  CHECK((learner.trace().q - eval).cwiseAbs().maxCoeff() > 1e-6);
  // The value target: exactly the inference evaluation of the target view.
  auto batch = random_batch<kQ>(3, 4, rng);
  batch.terminated.setZero();
  nn::Batch<double, 2> eps_td(2, 12);
  test::fill_normal(eps_td, rng);
  learner.compute_td_targets(batch, eps_td, &pair);
  const auto& tr = learner.trace();
  nn::Batch<double, 1> target(1, 12);
  learner.model().ensemble_value(learner.target_value_params().data(),
                                 learner.model().concat(tr.true_zs.middleCols(4, 12), tr.td_action, ws), target, ws,
                                 pair, Reduce::minimum);
  CHECK(tr.td_targets == (batch.reward.array() + learner.model().discount() * target.array()).matrix());
  // The planner: action_value is an inference call (no dropout): repeatable.
  nn::Batch<double, 1> first(1, 8), again(1, 8);
  Rng r1(1), r2(1);
  learner.model().action_value(zs, learner.trace().pi_action.leftCols(8), first, ws, r1);
  learner.model().action_value(zs, learner.trace().pi_action.leftCols(8), again, ws, r2);
  CHECK(first == again);
}

TEST_CASE("an episodic model's value target stops at a predicted termination", "[recipes][episodic]") {
  // Q-iteration: the stored flag masks the bootstrap.
  QLearner q(tdmpc2_model(true), tdmpc2_learner(), 6);
  Rng rng(8);
  auto batch = random_batch<kQ>(3, 4, rng);
  nn::Batch<double, 2> eps(2, 12);
  test::fill_normal(eps, rng);
  q.compute_td_targets(batch, eps);
  for (Index j = 0; j < 12; ++j) {
    if (batch.terminated(0, j) == 1.0) CHECK(q.trace().td_targets(0, j) == batch.reward(0, j));
  }
  // The model-based target: the termination head at the imagined next latent masks it.
  ModelConfig vm;
  vm.discount = 0.99;
  vm.episodic = true;
  LearnerConfig vl;
  vl.value_dropout = 0.0;
  VLearner v(vm, vl, 6);
  using M = VLearner::ModelType;
  Rng vrng(8);
  const auto vbatch = random_batch<kV>(3, 4, vrng);
  // A head that predicts termination everywhere: last bias +5.
  auto& head = v.model().termination_params();
  head.tail(M::Termination::LayerAt<2>::param_count).setZero();
  head(head.size() - 1) = 5.0;
  v.compute_td_targets(vbatch, eps);
  CHECK(v.trace().td_alive.isZero(0));
  CHECK(v.trace().td_targets == v.trace().td_reward);  // r̂ only, no bootstrap
  head(head.size() - 1) = -5.0;  // never terminal: the BMPC target
  v.compute_td_targets(vbatch, eps);
  CHECK((v.trace().td_alive.array() == 1.0).all());
  CHECK(v.trace().td_targets ==
        (v.trace().td_reward.array() + v.model().discount() * v.trace().td_target_value.array()).matrix());
}

}  // namespace recipe_checks
