// The learner's complete losses against finite differences (double, every parameter
// group, dropout off), learning on fixed synthetic data, initialisation, and validation.

#include <catch2/catch.hpp>

#include "bmpc/learn.hpp"
#include "bmpc/model.hpp"
#include "support/finite_difference.hpp"
#include "support/rejects.hpp"

using namespace bmpc;
using nn::Index;

// The file's own namespace: the folder's tests compile as one unity file.
namespace learner_checks {

constexpr Dims kTiny{.obs = 5, .action = 2, .latent = 16, .mlp = 12, .enc = 10};
using Tiny = Learner<kTiny, double>;
using TinyModel = Model<kTiny, double>;

// The model settings of the tests: γ = 0.99, otherwise the defaults.
ModelConfig model_config() {
  ModelConfig config;
  config.discount = 0.99;
  return config;
}

template <Dims D, typename S>
TrainingBatch<D, S> random_batch(int horizon, Index size, Rng& rng) {
  TrainingBatch<D, S> batch;
  batch.resize(horizon, size);
  test::fill_normal(batch.obs, rng);
  for (Index i = 0; i < batch.action.size(); ++i) {
    batch.action.data()[i] = static_cast<S>(2.0 * rng.uniform() - 1.0);
    batch.expert_mean.data()[i] = static_cast<S>(1.6 * rng.uniform() - 0.8);
    batch.expert_std.data()[i] = static_cast<S>(0.1 + rng.uniform());
  }
  test::fill_normal(batch.reward, rng, 3.0);
  return batch;
}

// Default initialisation zeroes the last reward and value layers; perturb everything so
// that every term of every gradient is exercised.
void perturb(nn::Arena<double>& arena, Rng& rng, double std) {
  for (Index i = 0; i < arena.size(); ++i) arena[i] += std * rng.normal();
}

struct Group {
  const char* name;
  Index offset;
  Index size;
};


TEST_CASE("the complete model loss matches finite differences", "[model][gradient]") {
  LearnerConfig config;
  config.value_dropout = 0.0;
  Tiny learner(model_config(), config, 3);
  Rng rng(17);
  perturb(learner.model().model_params(), rng, 0.3);
  perturb(learner.model().policy_params(), rng, 0.3);
  learner.target_value_params() = learner.model().model_params().segment(TinyModel::value_offset,
                                                                       learner.target_value_params().size());
  const auto batch = random_batch<kTiny, double>(3, 5, rng);
  nn::Batch<double, 2> eps(2, 15);
  test::fill_normal(eps, rng);
  learner.compute_td_targets(batch, eps);  // targets are constants of the loss

  learner.model_forward(batch);
  learner.model_backward(batch);
  const nn::Arena<double> analytic = learner.model_grads();
  auto loss = [&] { return learner.model_forward(batch).total; };

  const Group groups[] = {
      {"encoder", TinyModel::encoder_offset, Tiny::Encoder::param_count},
      {"dynamics", TinyModel::dynamics_offset, Tiny::Dynamics::param_count},
      {"reward", TinyModel::reward_offset, Tiny::Reward::param_count},
      {"value.q0", TinyModel::value_offset, Tiny::Value::param_count},
      {"value.q1", TinyModel::value_offset + Tiny::Value::param_count, Tiny::Value::param_count},
  };
  for (const Group& g : groups) {
    INFO("group " << g.name);
    const Eigen::VectorXd numeric =
        test::numerical_gradient(loss, learner.model().model_params().data() + g.offset, g.size);
    const Eigen::VectorXd exact = analytic.segment(g.offset, g.size);
    CHECK(exact.norm() > 0.0);
    CHECK(test::relative_error(exact, numeric) < 1e-6);
  }
}

TEST_CASE("the complete policy loss matches finite differences", "[model][gradient]") {
  Tiny learner(model_config(), LearnerConfig{}, 5);
  Rng rng(23);
  perturb(learner.model().policy_params(), rng, 0.3);
  const Index size = 6;
  const int horizon = 3;
  const auto batch = random_batch<kTiny, double>(horizon, size, rng);
  nn::Batch<double, 16> zs(16, horizon * size);
  test::fill_normal(zs, rng);
  nn::Batch<double, 2> eps(2, horizon * size);
  test::fill_normal(eps, rng);
  auto expert_mean = batch.expert_mean;
  auto expert_std = batch.expert_std;
  expert_mean(0, 1) = std::numeric_limits<double>::quiet_NaN();  // read as N(0, 1)
  expert_std(0, 1) = std::numeric_limits<double>::quiet_NaN();
  learner.scale().set_value(1.7);  // held fixed: the scale carries no gradient

  learner.policy_forward(zs, expert_mean, expert_std, eps, size, false);
  learner.policy_backward(expert_mean, expert_std, size);
  const nn::Arena<double> analytic = learner.policy_grads();
  auto loss = [&] { return learner.policy_forward(zs, expert_mean, expert_std, eps, size, false); };
  const Eigen::VectorXd numeric =
      test::numerical_gradient(loss, learner.model().policy_params().data(), Tiny::policy_param_count);
  CHECK(analytic.norm() > 0.0);
  CHECK(test::relative_error(analytic, numeric) < 1e-6);
  CHECK(learner.scale().value() == 1.7);
}

TEST_CASE("losses fall on fixed synthetic data", "[model][learning]") {
  // Linear dynamics s' = 0.9 s + 0.5 B a with a reward that depends on the state; the
  // expert is a fixed function of the observation. One seed suffices: over learner seeds
  // 1-8 and data seeds 99-106 on an AMD EPYC family 26 (AVX-512), libxsmm and Eigen
  // kernels, last/first was 0.24-0.31 (total), 0.35-0.39 (reward), 0.007-0.010
  // (consistency) and 0.008-0.013 (KL), far inside the bounds.
  constexpr Dims kSmall{.obs = 6, .action = 2, .latent = 32, .mlp = 64, .enc = 32};
  Learner<kSmall, float> learner(model_config(), LearnerConfig{}, 1);
  Rng rng(99);
  const int h = 3;
  const Index size = 64;
  TrainingBatch<kSmall, float> batch;
  batch.resize(h, size);
  for (Index b = 0; b < size; ++b) {
    Eigen::Matrix<float, 6, 1> s;
    for (int i = 0; i < 6; ++i) s(i) = static_cast<float>(rng.normal());
    for (int t = 0; t <= h; ++t) {
      batch.obs.col(t * size + b) = s;
      if (t == h) break;
      Eigen::Matrix<float, 2, 1> a;
      for (int i = 0; i < 2; ++i) a(i) = static_cast<float>(2.0 * rng.uniform() - 1.0);
      const Index j = t * size + b;
      batch.action.col(j) = a;
      batch.reward(0, j) = std::tanh(s(0)) + 0.5f * a(0) * s(1);
      batch.expert_mean.col(j) << std::tanh(s(2)), -std::tanh(s(3));
      batch.expert_std.col(j).setConstant(0.3f);
      s = 0.9f * s;
      s.head<2>() += 0.5f * a;
    }
  }
  UpdateInfo<float> first{}, last{};
  for (int step = 0; step < 300; ++step) {
    const auto info = learner.update(batch);
    REQUIRE_FALSE(info.skipped);
    if (step == 0) first = info;
    last = info;
  }
  INFO("consistency " << first.model.consistency << " -> " << last.model.consistency);
  INFO("reward " << first.model.reward << " -> " << last.model.reward);
  INFO("value " << first.model.value << " -> " << last.model.value);
  INFO("kl " << first.kl << " -> " << last.kl);
  CHECK(last.model.total < 0.5f * first.model.total);
  CHECK(last.model.reward < 0.5f * first.model.reward);
  CHECK(last.model.consistency < first.model.consistency);
  CHECK(last.kl < 0.5f * first.kl);
  CHECK(last.policy_updated);
}

TEST_CASE("pretraining updates skip the policy step but move the target", "[model]") {
  Tiny learner(model_config(), LearnerConfig{}, 2);
  Rng rng(4);
  const auto batch = random_batch<kTiny, double>(3, 4, rng);
  const nn::Arena<double> policy_before = learner.model().policy_params();
  const nn::Arena<double> target_before = learner.target_value_params();
  perturb(learner.model().model_params(), rng, 0.05);  // online and target now differ
  const auto info = learner.update(batch, UpdatePhase::pretraining);
  CHECK_FALSE(info.policy_updated);
  CHECK(learner.model().policy_params() == policy_before);
  CHECK(learner.target_value_params() != target_before);
  CHECK(learner.scale().value() == 1.0);
}

TEST_CASE("a non-finite loss skips the update and changes nothing", "[model]") {
  Tiny learner(model_config(), LearnerConfig{}, 2);
  Rng rng(6);
  auto batch = random_batch<kTiny, double>(3, 4, rng);
  batch.reward(0, 2) = std::numeric_limits<double>::quiet_NaN();
  const nn::Arena<double> params = learner.model().model_params();
  const nn::Arena<double> policy = learner.model().policy_params();
  const nn::Arena<double> target = learner.target_value_params();
  const auto info = learner.update(batch);
  CHECK(info.skipped);
  CHECK(learner.model().model_params() == params);
  CHECK(learner.model().policy_params() == policy);
  CHECK(learner.target_value_params() == target);
  CHECK(learner.rest_adam().step == 0);
  CHECK(learner.policy_adam().step == 0);
}

TEST_CASE("initialisation follows docs/algorithm.md, with the reference value option", "[model][init]") {
  Tiny spec(model_config(), LearnerConfig{}, 1);
  const Index last_w = Tiny::Value::offsets[2];
  const Index last_size = Tiny::Value::LayerAt<2>::param_count;
  for (int q = 0; q < 2; ++q) {
    CHECK(Eigen::Map<const Eigen::VectorXd>(spec.model().value_params(q) + last_w, last_size).isZero(0));
  }
  CHECK(spec.target_value_params() ==
        spec.model().model_params().segment(TinyModel::value_offset, spec.target_value_params().size()));
  const Index reward_last = TinyModel::reward_offset + Tiny::Reward::offsets[2];
  CHECK(spec.model().model_params().segment(reward_last, Tiny::Reward::LayerAt<2>::param_count).isZero(0));

  LearnerConfig reference;
  reference.value_init = ValueInit::reference;
  Tiny ref(model_config(), reference, 1);
  // First layer uniform in ±1/√latent, last weight zero, last bias uniform in ±1/√mlp.
  const Eigen::Map<const Eigen::VectorXd> first(ref.model().value_params(0), 16 * 12);
  CHECK(first.cwiseAbs().maxCoeff() <= 1.0 / std::sqrt(16.0));
  CHECK(first.cwiseAbs().maxCoeff() > 0.1);
  const double* last = ref.model().value_params(0) + last_w;
  CHECK(Eigen::Map<const Eigen::VectorXd>(last, 12 * 101).isZero(0));
  const Eigen::Map<const Eigen::VectorXd> bias(last + 12 * 101, 101);
  CHECK(bias.cwiseAbs().maxCoeff() <= 1.0 / std::sqrt(12.0));
  CHECK(bias.cwiseAbs().maxCoeff() > 0.0);
}

TEST_CASE("impossible model and learner configurations are rejected with a sentence", "[model][config]") {
  const ModelConfig valid = model_config();
  test::check_rejects<LearnerConfig>([](LearnerConfig& c) { c.td_horizon = 0; }, "td_horizon");
  test::check_rejects<ModelConfig>([](ModelConfig& c) { c.discount = 1.5; }, "discount", valid);
  test::check_rejects<ModelConfig>([](ModelConfig&) {}, "derives it from the episode length");  // -1: not resolved
  test::check_rejects<LearnerConfig>([](LearnerConfig& c) { c.rho = 0.0; }, "rho");
  test::check_rejects<LearnerConfig>([](LearnerConfig& c) { c.lr = -1.0; }, "lr");
  test::check_rejects<LearnerConfig>([](LearnerConfig& c) { c.adam_beta2 = 1.0; }, "adam_beta2");
  test::check_rejects<LearnerConfig>([](LearnerConfig& c) { c.grad_clip_norm = 0.0; }, "grad_clip_norm");
  test::check_rejects<LearnerConfig>([](LearnerConfig& c) { c.value_dropout = 1.0; }, "value_dropout");
  test::check_rejects<ModelConfig>([](ModelConfig& c) { c.vmin = 10.0; }, "vmin", valid);
  test::check_rejects<ModelConfig>([](ModelConfig& c) { c.policy.log_std = {1.0, -3.0}; }, "lo < hi", valid);
  CHECK_THROWS_AS(Tiny(valid, LearnerConfig{.td_horizon = 0}, 1), ConfigError);
  CHECK_THROWS_AS(Tiny(ModelConfig{}, LearnerConfig{}, 1), ConfigError);
  CHECK(discount_from_episode_length(500) == Approx(0.99).epsilon(1e-15));
  CHECK(discount_from_episode_length(10) == 0.95);
  CHECK(discount_from_episode_length(1e6) == 0.995);
}

TEST_CASE("presets have TD-MPC2's sizes", "[model]") {
  STATIC_REQUIRE(Preset1M<24, 6>.latent == 128);
  STATIC_REQUIRE(Preset1M<24, 6>.mlp == 384);
  STATIC_REQUIRE(Preset1M<24, 6>.enc == 256);
  STATIC_REQUIRE(Preset5M<24, 6>.latent == 512);
  STATIC_REQUIRE(Preset5M<24, 6>.mlp == 512);
  STATIC_REQUIRE(PresetSmall<24, 6>.latent == 64);
  STATIC_REQUIRE(PresetSmall<24, 6>.mlp == 256);
  STATIC_REQUIRE(PresetSmall<24, 6>.enc == 128);
  using Net1M = Networks<Preset1M<24, 6>>;
  STATIC_REQUIRE(Net1M::Encoder::widths == std::array<int, 3>{24, 256, 128});
  STATIC_REQUIRE(Net1M::Dynamics::widths == std::array<int, 4>{134, 384, 384, 128});
  STATIC_REQUIRE(Net1M::Policy::out_dim == 12);
  // num_enc_layers 3: two hidden encoder layers.
  using Deep = Networks<Dims{.obs = 7, .action = 1, .latent = 16, .mlp = 8, .enc = 9, .num_enc_layers = 3}>;
  STATIC_REQUIRE(Deep::Encoder::widths == std::array<int, 4>{7, 9, 9, 16});
}

}  // namespace learner_checks
