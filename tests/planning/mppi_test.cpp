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

// The planner's threads: one (the caller's), or two.
ThreadPool& serial() {
  static ThreadPool pool(1);
  return pool;
}
ThreadPool& pool_of(int threads) {
  static ThreadPool one(1), two(2);
  return threads == 1 ? one : two;
}
}  // namespace

static_assert(check_planning_model<Model3>());
static_assert(check_planning_model<Model<Dims{.obs = 4, .action = 2, .latent = 16, .mlp = 8, .enc = 8}>>());

// Tolerances, from 200 seeds × 4 targets (two near the box edge) at docs/algorithm.md's defaults,
// worst case in brackets: the final μ lies within 0.05 of the optimum (0.038); the
// returned a* is one elite drawn by weight, which scatters by about σ ≥ min_std = 0.05,
// so within 0.2 (0.162).
constexpr double kMeanTolerance = 0.05;
constexpr double kActionTolerance = 0.2;

TEST_CASE("the plan converges to the known optimum inside the box", "[planning]") {
  Model3 model;
  MppiConfig config;  // spec defaults
  const std::uint64_t seed = GENERATE(1, 2, 3, 4, 5);
  Mppi<Model3> planner(model, config, serial(), 1, seed);
  const Vec3 target(0.3, -0.6, 0.1);
  const auto& plan = planner.plan(model, observation(0.3, -0.6, 0.1), {.first_step = true, .noise = Noise::none});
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
  Mppi<Model3> planner(model, MppiConfig{}, serial(), 1, 3);
  const auto& plan = planner.plan(model, observation(2.0, -3.0, 0.5), {.first_step = true});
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
  Mppi<Model3> planner(model, config, serial(), 1, 4);
  const auto& plan = planner.plan(model, observation(0.2, 0.2, 0.2), {.first_step = true, .noise = Noise::none});
  CHECK((plan.std.array() >= 0.1).all());
  CHECK((plan.std.array() <= 1.5).all());
  CHECK((planner.final_std(0).array() >= 0.1 - 1e-12).all());
  CHECK_THAT(plan.std.maxCoeff(), WithinAbs(0.1, 1e-12));

  Model3 flat;
  flat.scale = 0.0;  // every candidate equal: σ stays wide, clamped to max_std
  Mppi<Model3> wide(flat, config, serial(), 1, 4);
  CHECK((wide.plan(flat, observation(0, 0, 0), {.first_step = true, .noise = Noise::none}).std.array() <= 1.5).all());
}

TEST_CASE("the warm start is the previous mean shifted by one step", "[planning]") {
  Model3 model;
  MppiConfig config;
  config.iterations = 1;
  config.min_std = config.max_std = 1e-9;  // candidates sit on the initial mean
  Mppi<Model3> planner(model, config, serial(), 1, 5);
  nn::Batch<double, 3> warm(3, 3);
  warm << 0.1, 0.2, 0.3,  //
      -0.1, -0.2, -0.3,   //
      0.5, 0.6, 0.7;
  planner.set_warm_start(warm);
  planner.plan(model, observation(0, 0, 0), {.noise = Noise::none});
  const Index c = config.num_pi_trajs;  // the first sampled (not policy) candidate
  CHECK_THAT((planner.candidates(0).col(c) - warm.col(1)).norm(), WithinAbs(0.0, 1e-8));
  CHECK_THAT((planner.candidates(1).col(c) - warm.col(2)).norm(), WithinAbs(0.0, 1e-8));
  CHECK_THAT(planner.candidates(2).col(c).norm(), WithinAbs(0.0, 1e-8));  // last entry 0
  // The kept mean is this plan's final mean.
  CHECK(planner.warm_start() == planner.final_mean(0));

  // A first step ignores the warm start.
  planner.set_warm_start(warm);
  planner.plan(model, observation(0, 0, 0), {.first_step = true, .noise = Noise::none});
  CHECK_THAT(planner.candidates(0).col(c).norm(), WithinAbs(0.0, 1e-8));
}

TEST_CASE("policy trajectories fill the first num_pi_trajs candidates", "[planning]") {
  Model3 model;
  model.policy_action << 0.25, -0.75, 0.5;
  MppiConfig config;
  Mppi<Model3> planner(model, config, serial(), 2, 6);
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
    Mppi<Model3> planner(model, MppiConfig{}, serial(), 1, 9);
    const auto& plan = planner.plan(model, observation(0.1, 0.1, 0.1), {.first_step = true, .noise = Noise::none});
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
  Mppi<Model3> planner(model, config, serial(), 4, 12);
  planner.plan(model, observation(0.5, 0.5, 0.5), {.first_step = true, .noise = Noise::none});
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
  Mppi<Model3> planner(model, config, serial(), 1, 13);
  double sum_sq = 0;
  int n = 0;
  for (int i = 0; i < 300; ++i) {
    const auto& plan = planner.plan(model, observation(0, 0, 0), {.first_step = true});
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
  CHECK(Mppi<QuadraticModel<19>>(m19, config, serial()).iterations() == 6);
  CHECK(Mppi<QuadraticModel<20>>(m20, config, serial()).iterations() == 8);
}

namespace {
using Tiny = Model<Dims{.obs = 6, .action = 3, .latent = 16, .mlp = 32, .enc = 16}>;

// Random weights everywhere, so that returns differ between candidates.
Tiny random_tiny(std::uint64_t seed) {
  ModelConfig model_config;
  model_config.discount = 0.99;
  Tiny model(model_config);
  Rng init(seed);
  model.initialize(init);
  for (Index i = 0; i < model.model_params().size(); ++i) {
    model.model_params()[i] += 0.05f * static_cast<float>(init.normal());
  }
  return model;
}
}  // namespace

TEST_CASE("same seed and thread count: bit-for-bit the same plans", "[planning][threads]") {
  const Tiny model = random_tiny(1);
  const int threads = GENERATE(1, 2);
  INFO("threads " << threads);
  MppiConfig config;
  Mppi<Tiny> a(model, config, pool_of(threads), 5, 42), b(model, config, pool_of(threads), 5, 42);
  nn::Batch<float, 6> obs = nn::Batch<float, 6>::Random(6, 5);
  for (int step = 0; step < 3; ++step) {
    const auto pa = a.plan(model, obs.col(0), {.first_step = step == 0});
    const auto pb = b.plan(model, obs.col(0), {.first_step = step == 0});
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

TEST_CASE("a model in bf16 computes within bf16's rounding of fp32, follows new weights, and plans", "[planning]") {
  const Tiny fp32 = random_tiny(2);
  Tiny bf16 = fp32;
  bf16.set_precision(nn::Precision::bf16);
  CHECK(bf16.precision() == nn::Precision::bf16);
  CHECK(fp32.precision() == nn::Precision::fp32);
  const Index n = 9;
  auto ws32 = fp32.make_workspace(n);
  auto ws16 = bf16.make_workspace(n);
  const nn::Batch<float, 6> obs = nn::Batch<float, 6>::Random(6, n);
  const nn::Batch<float, 3> a = nn::Batch<float, 3>::Random(3, n);
  nn::Batch<float, 16> z32(16, n), z16(16, n), next32(16, n), next16(16, n);
  nn::Batch<float, 1> r32(1, n), r16(1, n);
  fp32.encode(obs, z32, ws32);
  bf16.encode(obs, z16, ws16);
  // SimNorm latents: every entry in [0, 1]; bf16 keeps 8 significant bits at each layer.
  CHECK(z16 != z32);
  CHECK((z16 - z32).cwiseAbs().maxCoeff() < 0.05f);
  fp32.next(z32, a, next32, ws32);
  bf16.next(z32, a, next16, ws16);
  CHECK((next16 - next32).cwiseAbs().maxCoeff() < 0.05f);
  fp32.reward(z32, a, r32, ws32);
  bf16.reward(z32, a, r16, ws16);
  CHECK((r16 - r32).cwiseAbs().maxCoeff() < 0.05f * (1 + r32.cwiseAbs().maxCoeff()));
  // A workspace made in fp32 keeps computing in fp32, even on a bf16 model.
  auto ws_fp32_made = fp32.make_workspace(n);
  nn::Batch<float, 16> z_other(16, n);
  bf16.encode(obs, z_other, ws_fp32_made);
  CHECK(z_other == z32);
  // New weights by copy_parameters_from: converted again.
  Tiny other = fp32;
  for (Index i = 0; i < other.model_params().size(); ++i) other.model_params()[i] *= -1.0f;
  Tiny other_bf16 = bf16;  // shares the conversion until one of them converts again
  other_bf16.copy_parameters_from(other);
  auto ws_other = other_bf16.make_workspace(n);
  auto ws_other32 = other.make_workspace(n);
  other_bf16.encode(obs, z16, ws_other);
  other.encode(obs, z32, ws_other32);
  CHECK((z16 - z32).cwiseAbs().maxCoeff() < 0.05f);
  bf16.encode(obs, z_other, ws16);  // the first copy keeps its own weights' conversion
  fp32.encode(obs, z32, ws32);
  CHECK((z_other - z32).cwiseAbs().maxCoeff() < 0.05f);
  // A target copy of the ensemble is read in fp32, this model's own members in bf16.
  const auto target = bf16.model_params();
  const float* target_members = target.data() + Tiny::value_offset;
  nn::Batch<float, 1> v16(1, n), v32(1, n);
  fp32.encode(obs, z32, ws32);
  bf16.ensemble_value(target_members, z32, v16, ws16, {0, 1}, Reduce::average);
  fp32.ensemble_value(target_members, z32, v32, ws32, {0, 1}, Reduce::average);
  CHECK(v16 == v32);
  bf16.ensemble_value(bf16.model_params().data() + Tiny::value_offset, z32, v16, ws16, {0, 1}, Reduce::average);
  CHECK(v16 != v32);
  CHECK((v16 - v32).cwiseAbs().maxCoeff() < 0.05f * (1 + v32.cwiseAbs().maxCoeff()));
  // It plans, in bf16: the same seed and draws give another plan than fp32's.
  MppiConfig config;
  Mppi<Tiny> planner16(bf16, config, pool_of(1), 1, 42), planner32(fp32, config, pool_of(1), 1, 42);
  const auto plan16 = planner16.plan(bf16, obs.col(0), {.first_step = true, .noise = Noise::none});
  const auto plan32 = planner32.plan(fp32, obs.col(0), {.first_step = true, .noise = Noise::none});
  CHECK(plan16.action.allFinite());
  CHECK(plan16.value != plan32.value);
  CHECK(std::abs(plan16.value - plan32.value) < 0.05f * (1 + std::abs(plan32.value)));
}

TEST_CASE("two threads converge like one", "[planning][threads]") {
  Model3 model;
  MppiConfig config;
  Mppi<Model3> planner(model, config, pool_of(2), 3, 21);
  CHECK(planner.threads() == 2);
  const auto& plan = planner.plan(model, observation(-0.3, 0.4, 0.0), {.first_step = true, .noise = Noise::none});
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
  test::check_rejects<MppiConfig>([](MppiConfig& c) { c.chunk_columns = 0; }, "chunk_columns");
  Model3 model;
  CHECK_THROWS_AS(Mppi<Model3>(model, MppiConfig{.num_elites = 0}, serial()), ConfigError);
  CHECK_THROWS_AS(Mppi<Model3>(model, MppiConfig{}, serial(), 0), ConfigError);
}

namespace {
// A fake clock for time budgets: each call returns the time the test set.
std::int64_t fake_now = 0;
std::int64_t fake_clock() noexcept { return fake_now; }

// The quadratic model whose terminal value advances the fake clock by 1 ms: with one
// thread and one chunk, one MPPI iteration takes exactly 1 ms of fake time.
struct SlowModel : QuadraticModel<3> {
  void value(nn::ConstBatchRef<double, 3> z, nn::BatchRef<double, 1> v, Workspace& ws, Rng& rng) const noexcept {
    QuadraticModel<3>::value(z, v, ws, rng);
    fake_now += 1'000'000;
  }
};

// The quadratic model without a policy: members a configuration does not need are optional.
struct NoPolicyModel {
  using Scalar = double;
  static constexpr int obs_dim = 3, action_dim = 3, latent_dim = 3;
  struct Workspace {};
  QuadraticModel<3> inner;
  Workspace make_workspace(Index) const { return {}; }
  double discount() const { return 0.99; }
  void encode(nn::ConstBatchRef<double, 3> o, nn::BatchRef<double, 3> z, Workspace&) const { z = o; }
  void next(nn::ConstBatchRef<double, 3> z, nn::ConstBatchRef<double, 3>, nn::BatchRef<double, 3> n, Workspace&) const {
    n = z;
  }
  void reward(nn::ConstBatchRef<double, 3> z, nn::ConstBatchRef<double, 3> a, nn::BatchRef<double, 1> r,
              Workspace&) const {
    r = -(a - z).colwise().squaredNorm();
  }
  void value(nn::ConstBatchRef<double, 3>, nn::BatchRef<double, 1> v, Workspace&, Rng&) const { v.setZero(); }
};
static_assert(check_planning_model<NoPolicyModel>());
static_assert(!HasPolicy<NoPolicyModel>);

// Every step earns 1, and a state is terminal once its first latent entry passes 1: the
// latent's first entry counts the steps taken.
struct CountingModel : NoPolicyModel {
  void next(nn::ConstBatchRef<double, 3> z, nn::ConstBatchRef<double, 3>, nn::BatchRef<double, 3> n, Workspace&) const {
    n = z;
    n.row(0).array() += 1.0;
  }
  void reward(nn::ConstBatchRef<double, 3>, nn::ConstBatchRef<double, 3>, nn::BatchRef<double, 1> r, Workspace&) const {
    r.setOnes();
  }
  void value(nn::ConstBatchRef<double, 3>, nn::BatchRef<double, 1> v, Workspace&, Rng&) const { v.setConstant(10.0); }
  void termination(nn::ConstBatchRef<double, 3> z, nn::BatchRef<double, 1> done, Workspace&) const {
    done = (z.row(0).array() > 1.5).cast<double>().matrix();
  }
};
static_assert(HasTermination<CountingModel>);
}  // namespace

TEST_CASE("a time budget stops the iterations early, reproducibly", "[planning][budget]") {
  SlowModel model;
  MppiConfig config;
  config.chunk_columns = config.num_samples;  // one chunk: one value call per iteration
  Mppi<SlowModel> planner(model, config, serial(), 1, 31);
  planner.set_clock(fake_clock);
  const auto obs = observation(0.3, -0.2, 0.1);

  SECTION("without a budget every iteration runs") {
    CHECK(planner.plan(model, obs, {.first_step = true}).iterations == 6);
  }
  SECTION("an iteration runs only when it can end within the budget") {
    // Iterations take 1 ms: before the third, 2 ms have passed and a third would end at 3 ms.
    const auto& plan = planner.plan(model, obs, {.first_step = true, .budget = std::chrono::microseconds(2500)});
    CHECK(plan.iterations == 2);
    // The result equals a plan configured with that many iterations.
    MppiConfig two = config;
    two.iterations = 2;
    Mppi<SlowModel> reference(model, two, serial(), 1, 31);
    const auto& expected = reference.plan(model, obs, {.first_step = true});
    CHECK(plan.action == expected.action);
    CHECK(plan.mean == expected.mean);
    CHECK(plan.std == expected.std);
    CHECK(plan.value == expected.value);
    CHECK(planner.warm_start() == reference.warm_start());
  }
  SECTION("at least one iteration always runs") {
    CHECK(planner.plan(model, obs, {.first_step = true, .budget = std::chrono::nanoseconds(1)}).iterations == 1);
  }
}

TEST_CASE("a model without a policy plans without policy trajectories", "[planning]") {
  NoPolicyModel model;
  CHECK_THROWS_WITH(Mppi<NoPolicyModel>(model, MppiConfig{}, serial()),
                    Catch::Matchers::Contains("set num_pi_trajs = 0"));
  MppiConfig config;
  config.num_pi_trajs = 0;
  Mppi<NoPolicyModel> planner(model, config, serial(), 1, 3);
  const auto& plan = planner.plan(model, observation(0.4, -0.1, 0.2), {.first_step = true, .noise = Noise::none});
  CHECK((plan.mean - Vec3(0.4, -0.1, 0.2)).cwiseAbs().maxCoeff() < kActionTolerance);
}

TEST_CASE("after a predicted termination, rewards and the terminal value count zero", "[planning][termination]") {
  CountingModel model;
  MppiConfig config;
  config.num_pi_trajs = 0;
  config.iterations = 1;
  Mppi<CountingModel> planner(model, config, serial(), 1, 5);
  planner.plan(model, observation(0, 0, 0), {.first_step = true});
  // z₁ has counter 1 (alive), z₂ counter 2 (terminal): rewards r₀ and r₁ count, r₂ and
  // the terminal value do not.
  const double g = model.discount();
  for (Index c = 0; c < config.num_samples; ++c) CHECK_THAT(planner.returns()(0, c), WithinRel(1.0 + g, 1e-12));
}
