// MPPI behaviour on a model whose best action sequence is known.

#include <catch2/catch.hpp>

#include "bmpc/model.hpp"
#include "bmpc/planning/mppi.hpp"
#include "planning/quadratic_model.hpp"
#include "support/rejects.hpp"

using namespace bmpc;
using bmpc::test::QuadraticModel;
using Catch::Matchers::WithinAbs;
using Catch::Matchers::WithinRel;
using nn::Index;

namespace {
using Model3 = QuadraticModel<3>;
using Vec3 = Eigen::Matrix<double, 3, 1>;

nn::Batch<double, 3> observation(double a, double b, double c) {
  nn::Batch<double, 3> obs(3, 1);
  obs << a, b, c;
  return obs;
}
}  // namespace

static_assert(PlanningModel<Model3>);
static_assert(PlanningModel<WorldModel<Dims{.obs = 4, .action = 2, .latent = 16, .mlp = 8, .enc = 8}>>);

// Tolerances, from 200 seeds × 4 targets (two near the box edge) at the spec defaults,
// worst case in brackets: the final μ lies within 0.05 of the optimum (0.038); the
// returned a* is one elite drawn by weight, which scatters by about σ ≥ min_std = 0.05,
// so within 0.2 (0.162).
constexpr double kMeanTolerance = 0.05;
constexpr double kActionTolerance = 0.2;

TEST_CASE("the plan converges to the known optimum inside the box", "[planning]") {
  Model3 model;
  MppiConfig config;  // spec defaults
  const std::uint64_t seed = GENERATE(1, 2, 3, 4, 5);
  Mppi<Model3> planner(model, config, 1, seed);
  const Vec3 target(0.3, -0.6, 0.1);
  const auto& plan = planner.plan(model, observation(0.3, -0.6, 0.1), true, true);
  INFO("seed " << seed << ", a* = " << plan.mean.transpose());
  CHECK((plan.mean - target).cwiseAbs().maxCoeff() < kActionTolerance);
  CHECK(plan.action == plan.mean);  // eval mode: no noise
  for (int t = 0; t < 3; ++t) {
    CHECK((planner.final_mean(0).col(t) - target).cwiseAbs().maxCoeff() < kMeanTolerance);
  }
  // The value is the chosen elite's return: three steps of -‖a - a*‖².
  CHECK(plan.value <= 0.0);
  CHECK(plan.value > -3 * 3 * kActionTolerance * kActionTolerance);
}

TEST_CASE("actions are clamped to [-1, 1]", "[planning]") {
  Model3 model;
  Mppi<Model3> planner(model, MppiConfig{}, 1, 3);
  const auto& plan = planner.plan(model, observation(2.0, -3.0, 0.5), true, false);
  CHECK(plan.mean(0) > 0.95);
  CHECK(plan.mean(1) < -0.95);
  CHECK((plan.action.array().abs() <= 1.0).all());
  for (int t = 0; t < 3; ++t) CHECK((planner.candidates(t).array().abs() <= 1.0).all());
}

TEST_CASE("σ stays within [min_std, max_std]", "[planning]") {
  Model3 model;
  model.scale = 100.0;  // sharp: σ collapses to min_std
  MppiConfig config;
  config.min_std = 0.1;
  config.max_std = 1.5;
  Mppi<Model3> planner(model, config, 1, 4);
  const auto& plan = planner.plan(model, observation(0.2, 0.2, 0.2), true, true);
  CHECK((plan.std.array() >= 0.1).all());
  CHECK((plan.std.array() <= 1.5).all());
  CHECK((planner.final_std(0).array() >= 0.1 - 1e-12).all());
  CHECK_THAT(plan.std.maxCoeff(), WithinAbs(0.1, 1e-12));

  Model3 flat;
  flat.scale = 0.0;  // every candidate equal: σ stays wide, clamped to max_std
  Mppi<Model3> wide(flat, config, 1, 4);
  CHECK((wide.plan(flat, observation(0, 0, 0), true, true).std.array() <= 1.5).all());
}

TEST_CASE("the warm start is the previous mean shifted by one step", "[planning]") {
  Model3 model;
  MppiConfig config;
  config.iterations = 1;
  config.min_std = config.max_std = 1e-9;  // candidates sit on the initial mean
  Mppi<Model3> planner(model, config, 1, 5);
  nn::Batch<double, 3> warm(3, 3);
  warm << 0.1, 0.2, 0.3,  //
      -0.1, -0.2, -0.3,   //
      0.5, 0.6, 0.7;
  planner.set_warm_start(warm);
  planner.plan(model, observation(0, 0, 0), false, true);
  const Index c = config.num_pi_trajs;  // the first sampled (not policy) candidate
  CHECK_THAT((planner.candidates(0).col(c) - warm.col(1)).norm(), WithinAbs(0.0, 1e-8));
  CHECK_THAT((planner.candidates(1).col(c) - warm.col(2)).norm(), WithinAbs(0.0, 1e-8));
  CHECK_THAT(planner.candidates(2).col(c).norm(), WithinAbs(0.0, 1e-8));  // last entry 0
  // The kept mean is this plan's final mean.
  CHECK(planner.warm_start() == planner.final_mean(0));

  // A first step ignores the warm start.
  planner.set_warm_start(warm);
  planner.plan(model, observation(0, 0, 0), true, true);
  CHECK_THAT(planner.candidates(0).col(c).norm(), WithinAbs(0.0, 1e-8));
}

TEST_CASE("policy trajectories fill the first num_pi_trajs candidates", "[planning]") {
  Model3 model;
  model.policy_action << 0.25, -0.75, 0.5;
  MppiConfig config;
  Mppi<Model3> planner(model, config, 2, 6);
  nn::Batch<double, 3> obs = nn::Batch<double, 3>::Zero(3, 2);
  nn::Batch<double, 3> mean(3, 2), stdev(3, 2);
  nn::Batch<double, 1> value(1, 2);
  planner.plan_batch(model, obs, mean, stdev, value);
  for (Index o = 0; o < 2; ++o) {
    for (int t = 0; t < 3; ++t) {
      const auto cands = planner.candidates(t).middleCols(o * config.num_samples, config.num_samples);
      for (int s = 0; s < config.num_pi_trajs; ++s) CHECK(cands.col(s) == model.policy_action);
      CHECK(cands.col(config.num_pi_trajs) != model.policy_action);
    }
  }
}

TEST_CASE("Gumbel-max selection follows the weights", "[planning]") {
  const double weights[] = {0.1, 0.2, 0.3, 0.4, 0.0};
  Rng rng(11);
  int counts[5] = {};
  const int draws = 200000;
  for (int i = 0; i < draws; ++i) ++counts[gumbel_argmax(weights, 5, rng)];
  for (int i = 0; i < 5; ++i) {
    INFO("index " << i);
    CHECK_THAT(counts[i] / double(draws), WithinAbs(weights[i], 0.005));
  }
  CHECK(counts[4] == 0);

  SECTION("the plan's a* is one of the elites") {
    Model3 model;
    Mppi<Model3> planner(model, MppiConfig{}, 1, 9);
    const auto& plan = planner.plan(model, observation(0.1, 0.1, 0.1), true, true);
    bool found = false;
    for (int e = 0; e < 64; ++e) {
      found = found || planner.candidates(0).col(planner.elite_indices(0)[e]) == plan.mean;
    }
    CHECK(found);
    double sum = 0;
    for (int e = 0; e < 64; ++e) sum += planner.elite_weights(0)[e];
    CHECK_THAT(sum, WithinAbs(1.0, 1e-12));
  }
}

TEST_CASE("batch plans: each observation its own plan, the warm start untouched", "[planning]") {
  Model3 model;
  MppiConfig config;
  Mppi<Model3> planner(model, config, 4, 12);
  planner.plan(model, observation(0.5, 0.5, 0.5), true, true);
  const nn::Batch<double, 3> warm = planner.warm_start();
  nn::Batch<double, 3> obs(3, 3), mean(3, 3), stdev(3, 3);
  nn::Batch<double, 1> value(1, 3);
  obs << 0.2, -0.4, 0.9,  //
      0.0, 0.7, -0.8,     //
      -0.5, 0.1, 0.3;
  planner.plan_batch(model, obs, mean, stdev, value);
  for (Index o = 0; o < 3; ++o) {
    INFO("observation " << o << ": " << mean.col(o).transpose());
    CHECK((mean.col(o) - obs.col(o)).cwiseAbs().maxCoeff() < kActionTolerance);
    CHECK((planner.final_mean(o).col(0) - obs.col(o)).cwiseAbs().maxCoeff() < kMeanTolerance);
    CHECK((stdev.col(o).array() >= config.min_std).all());
  }
  CHECK(planner.warm_start() == warm);
}

TEST_CASE("exploration noise: a = clamp(a* + σ₀ ε, -1, 1)", "[planning]") {
  Model3 model;
  MppiConfig config;
  config.min_std = 0.3;
  Mppi<Model3> planner(model, config, 1, 13);
  double sum_sq = 0;
  int n = 0;
  for (int i = 0; i < 300; ++i) {
    const auto& plan = planner.plan(model, observation(0, 0, 0), true, false);
    CHECK((plan.action.array().abs() <= 1.0).all());
    sum_sq += (plan.action - plan.mean).squaredNorm() / plan.std.squaredNorm() * 3;
    n += 3;
  }
  CHECK_THAT(sum_sq / n, WithinAbs(1.0, 0.2));  // ε ~ N(0, 1)
}

TEST_CASE("iterations: +2 for action_dim >= 20", "[planning]") {
  QuadraticModel<19> m19;
  QuadraticModel<20> m20;
  MppiConfig config;
  config.num_samples = 64;
  config.num_elites = 8;
  config.num_pi_trajs = 4;
  CHECK(Mppi<QuadraticModel<19>>(m19, config).iterations() == 6);
  CHECK(Mppi<QuadraticModel<20>>(m20, config).iterations() == 8);
}

TEST_CASE("same seed and thread count: bit-for-bit the same plans", "[planning][threads]") {
  using Tiny = WorldModel<Dims{.obs = 6, .action = 3, .latent = 16, .mlp = 32, .enc = 16}>;
  Tiny model(ModelConfig{}, 1);
  // Non-zero reward and value heads, so that returns differ between candidates.
  for (Index i = 0; i < model.model_params().size(); ++i) {
    model.model_params()[i] += 0.05f * static_cast<float>(model.rng().normal());
  }
  const int threads = GENERATE(1, 2);
  INFO("threads " << threads);
  MppiConfig config;
  config.threads = threads;
  Mppi<Tiny> a(model, config, 5, 42), b(model, config, 5, 42);
  nn::Batch<float, 6> obs = nn::Batch<float, 6>::Random(6, 5);
  for (int step = 0; step < 3; ++step) {
    const auto pa = a.plan(model, obs.col(0), step == 0, false);
    const auto pb = b.plan(model, obs.col(0), step == 0, false);
    CHECK(pa.action == pb.action);
    CHECK(pa.mean == pb.mean);
    CHECK(pa.std == pb.std);
    CHECK(pa.value == pb.value);
  }
  nn::Batch<float, 3> ma(3, 5), sa(3, 5), mb(3, 5), sb(3, 5);
  nn::Batch<float, 1> va(1, 5), vb(1, 5);
  a.plan_batch(model, obs, ma, sa, va);
  b.plan_batch(model, obs, mb, sb, vb);
  CHECK(ma == mb);
  CHECK(sa == sb);
  CHECK(va == vb);
  CHECK(a.returns() == b.returns());
}

TEST_CASE("two threads converge like one", "[planning][threads]") {
  Model3 model;
  MppiConfig config;
  config.threads = 2;
  Mppi<Model3> planner(model, config, 3, 21);
  CHECK(planner.threads() == 2);
  const auto& plan = planner.plan(model, observation(-0.3, 0.4, 0.0), true, true);
  CHECK((plan.mean - Vec3(-0.3, 0.4, 0.0)).cwiseAbs().maxCoeff() < kActionTolerance);
  CHECK((planner.final_mean(0).col(0) - Vec3(-0.3, 0.4, 0.0)).cwiseAbs().maxCoeff() < kMeanTolerance);
}

TEST_CASE("impossible planner configurations are rejected", "[planning][config]") {
  test::check_rejects<MppiConfig>([](MppiConfig& c) { c.num_elites = 600; }, "num_elites (600) must not exceed num_samples (512)");
  test::check_rejects<MppiConfig>([](MppiConfig& c) { c.num_pi_trajs = 512; }, "num_pi_trajs (512) must be below num_samples");
  test::check_rejects<MppiConfig>([](MppiConfig& c) { c.min_std = 3.0; }, "min_std must not exceed max_std");
  test::check_rejects<MppiConfig>([](MppiConfig& c) { c.horizon = 0; }, "horizon");
  test::check_rejects<MppiConfig>([](MppiConfig& c) { c.iterations = 0; }, "iterations");
  test::check_rejects<MppiConfig>([](MppiConfig& c) { c.temperature = 0.0; }, "temperature");
  test::check_rejects<MppiConfig>([](MppiConfig& c) { c.threads = 0; }, "threads");
  Model3 model;
  CHECK_THROWS_AS(Mppi<Model3>(model, MppiConfig{.num_elites = 0}), ConfigError);
}
