// The inference model and the learner against the golden reference values of one complete BMPC update
// (tests/data/bmpc_tiny.json, double precision, rtol 1e-9 and atol 1e-12 of each
// array's largest entry): every network stage, the maths helpers, the running scale,
// the TD targets, each loss, every gradient, the clipped variant, both Adam steps and
// the Polyak target update.

#include <catch2/catch.hpp>

#include <map>
#include <set>

#include "bmpc/learn.hpp"
#include "bmpc/model.hpp"
#include "bmpc/planning/config.hpp"
#include "support/golden.hpp"

using namespace bmpc;
using bmpc::test::array;
using bmpc::test::check_close;
using bmpc::test::check_scalar;
using bmpc::test::golden;
using bmpc::test::Json;
using nn::Index;

// The file's own namespace: the folder's tests compile as one unity file.
namespace golden_bmpc {

constexpr Dims kTiny{.obs = 5, .action = 2, .latent = 16, .mlp = 12, .enc = 10};
using Golden = Learner<kTiny, double>;
using Inference = bmpc::Model<kTiny, double>;
constexpr int kH = 3;
constexpr Index kB = 4;

ModelConfig golden_model_config() {
  ModelConfig config;
  config.discount = golden().at("config").at("discount").get<double>();
  return config;
}

LearnerConfig golden_config() {
  LearnerConfig config;
  config.value_dropout = golden().at("config").at("dropout").get<double>();
  return config;
}

/// A golden [rows, cols] row-major tensor as column-major data of our layout.
test::Array column_major(const Json& node, Index rows, Index cols) {
  const test::Array a = array(node);
  const Eigen::MatrixXd m = a.matrix(rows, cols);
  return test::Array{{rows, cols}, std::vector<double>(m.data(), m.data() + m.size())};
}

void load_parameters(Golden& learner, const Json& params) {
  std::set<std::string> seen;
  learner.for_each_tensor([&](const std::string& name, const nn::TensorInfo& t, double* p, double*) {
    INFO("tensor " << name);
    REQUIRE(params.contains(name));
    const test::Array a = column_major(params.at(name), t.rows, t.cols);
    std::copy(a.data.begin(), a.data.end(), p);
    seen.insert(name);
  });
  CHECK(seen.size() == params.size());  // every golden tensor has a place in the model
}

/// Compares the tensors named in `expected` with the model's parameters (or gradients).
void check_tensors(Golden& learner, const Json& expected, bool gradients, const std::string& what) {
  int compared = 0;
  learner.for_each_tensor([&](const std::string& name, const nn::TensorInfo& t, double* p, double* g) {
    if (!expected.contains(name)) return;
    const double* data = gradients ? g : p;
    REQUIRE(data != nullptr);
    check_close(what + " " + name, Eigen::Map<const Eigen::VectorXd>(data, t.size()),
                column_major(expected.at(name), t.rows, t.cols));
    ++compared;
  });
  CHECK(compared == static_cast<int>(expected.size()));
}

TrainingBatch<kTiny, double> golden_batch() {
  const Json& b = golden().at("batch");
  TrainingBatch<kTiny, double> batch;
  batch.resize(kH, kB);
  batch.obs = array(b.at("obs")).batch();
  batch.action = array(b.at("action")).batch();
  batch.reward = array(b.at("reward")).batch();
  batch.expert_mean = array(b.at("expert_mean")).batch();
  batch.expert_std = array(b.at("expert_std")).batch();
  return batch;
}

nn::Batch<double, 2> golden_noise(const char* key) { return array(golden().at("batch").at(key)).batch(); }

Golden golden_learner(LearnerConfig config = golden_config()) {
  Golden learner(golden_model_config(), config, 0);
  load_parameters(learner, golden().at("params_init"));
  return learner;
}

// Every stage of a network (linear, ln, activation per layer) from the golden input.
template <typename Net, std::size_t I = 0>
void check_trace(const double* params, const Eigen::MatrixXd& input, const Json& trace,
                 const std::string& net) {
  using Layer = typename Net::template LayerAt<I>;
  constexpr int in = Layer::in_dim;
  constexpr int out = Layer::out_dim;
  const std::string prefix = net + ".layer" + std::to_string(I) + ".";
  const double* p = params + Net::offsets[I];
  nn::Batch<double, in> x = input;
  nn::Batch<double, out> y(out, x.cols());
  nn::Linear<in, out>{}.template forward<double>(p, x, y);
  if (trace.contains("layer" + std::to_string(I) + ".linear")) {
    check_close(prefix + "linear", y, trace.at("layer" + std::to_string(I) + ".linear"));
  }
  Eigen::MatrixXd stage = y;
  if constexpr (Layer::param_count > nn::Linear<in, out>::param_count) {
    nn::Batch<double, out> normed(out, x.cols());
    nn::LayerNorm<out>{}.template forward<double>(p + nn::Linear<in, out>::param_count, y, normed);
    check_close(prefix + "ln", normed, trace.at("layer" + std::to_string(I) + ".ln"));
    using Act = typename Layer::Activation;
    Act::forward(normed);
    const std::string act = std::is_same_v<Act, nn::Mish> ? "mish" : "simnorm";
    check_close(prefix + act, normed, trace.at("layer" + std::to_string(I) + "." + act));
    stage = normed;
  }
  if constexpr (I + 1 < Net::num_layers) check_trace<Net, I + 1>(params, stage, trace, net);
}


TEST_CASE("golden: configuration and discount", "[golden]") {
  const Json& c = golden().at("config");
  const LearnerConfig defaults;
  const ModelConfig model_defaults;
  CHECK(discount_from_episode_length(c.at("episode_length").get<double>()) == c.at("discount").get<double>());
  CHECK(MppiConfig{}.horizon == c.at("horizon").get<int>());
  CHECK(defaults.rho == c.at("rho").get<double>());
  CHECK(defaults.consistency_coef == c.at("consistency_coef").get<double>());
  CHECK(defaults.reward_coef == c.at("reward_coef").get<double>());
  CHECK(defaults.value_coef == c.at("value_coef").get<double>());
  CHECK(defaults.entropy_coef == c.at("entropy_coef").get<double>());
  CHECK(defaults.lr == c.at("lr").get<double>());
  CHECK(defaults.enc_lr_scale == c.at("enc_lr_scale").get<double>());
  CHECK(defaults.adam_eps == c.at("adam_eps").get<double>());
  CHECK(defaults.pi_adam_eps == c.at("pi_adam_eps").get<double>());
  CHECK(defaults.grad_clip_norm == c.at("grad_clip_norm").get<double>());
  CHECK(defaults.tau == c.at("tau").get<double>());
  CHECK(model_defaults.policy.log_std.lo == c.at("log_std_min").get<double>());
  CHECK(model_defaults.policy.log_std.hi == c.at("log_std_max").get<double>());
  CHECK(model_defaults.policy.explore_log_std.lo == c.at("expl_log_std_min").get<double>());
  CHECK(model_defaults.policy.explore_log_std.hi == c.at("expl_log_std_max").get<double>());
  CHECK(log_prob_constant == c.at("log_prob_constant").get<double>());
  CHECK(entropy_ratio_epsilon == c.at("entropy_scale_epsilon").get<double>());
  CHECK(Golden::Encoder::widths == std::array<int, 3>{5, 10, 16});
  CHECK(Golden::Dynamics::widths == std::array<int, 4>{18, 12, 12, 16});
  CHECK(Golden::Reward::widths == std::array<int, 4>{18, 12, 12, 101});
  CHECK(Golden::Policy::widths == std::array<int, 4>{16, 12, 12, 4});
  CHECK(Golden::Value::widths == std::array<int, 4>{16, 12, 12, 101});
}

TEST_CASE("golden: every network's forward, stage by stage", "[golden]") {
  Golden learner = golden_learner();
  const Inference& model = learner.model();
  const Json& nets = golden().at("nets");
  auto ws = model.make_workspace(kB);
  const double* p = model.model_params().data();

  SECTION("encoder") {
    const Json& e = nets.at("encoder");
    nn::Batch<double, 5> obs = array(e.at("input")).batch();
    nn::Batch<double, 16> z(16, kB);
    model.encode(obs, z, ws);
    check_close("encoder output", z, e.at("output"));
    check_trace<Golden::Encoder>(p + Inference::encoder_offset, obs, e.at("trace"), "encoder");
  }
  SECTION("dynamics") {
    const Json& e = nets.at("dynamics");
    nn::Batch<double, 16> z = array(e.at("input_z")).batch();
    nn::Batch<double, 2> a = array(e.at("input_a")).batch();
    nn::Batch<double, 16> next(16, kB);
    model.next(z, a, next, ws);
    check_close("dynamics output", next, e.at("output"));
    check_trace<Golden::Dynamics>(p + Inference::dynamics_offset, array(e.at("input_concat")).batch(),
                                 e.at("trace"), "dynamics");
  }
  SECTION("reward") {
    const Json& e = nets.at("reward");
    nn::Batch<double, 16> z = array(e.at("input_z")).batch();
    nn::Batch<double, 2> a = array(e.at("input_a")).batch();
    nn::Batch<double, 1> r(1, kB);
    model.reward(z, a, r, ws);
    check_close("reward logits", ws.logits.leftCols(kB), e.at("logits"));
    check_close("reward decoded", r, e.at("decoded"));
    nn::Batch<double, 18> za(18, kB);
    za << z, a;
    check_trace<Golden::Reward>(p + Inference::reward_offset, za, e.at("trace"), "reward");
  }
  SECTION("value and target value ensembles") {
    for (const char* key : {"value", "target_value"}) {
      const Json& e = nets.at(key);
      const bool target = std::string(key) == "target_value";
      nn::Batch<double, 16> z = array(e.at("input_z")).batch();
      Eigen::MatrixXd logits(101, 2 * kB), decoded(1, 2 * kB);
      for (int q = 0; q < 2; ++q) {
        const double* vp = target ? learner.target_params(q) : model.value_params(q);
        logits.middleCols(q * kB, kB) = Golden::Value{}.forward(vp, z);
        nn::Batch<double, 101> member = logits.middleCols(q * kB, kB);
        model.two_hot().decode_batch(member, decoded.middleCols(q * kB, kB));
      }
      check_close(std::string(key) + " logits", logits, e.at("logits"));
      check_close(std::string(key) + " decoded", decoded, e.at("decoded"));
      nn::Batch<double, 1> avg(1, kB);
      Rng rng(0);
      if (target) {
        learner.target_value(z, avg, ws, rng);
      } else {
        model.value(z, avg, ws, rng);
      }
      check_close(std::string(key) + " avg", avg, e.at("avg"));
    }
  }
  SECTION("policy, with both log-std bounds") {
    for (const char* key : {"policy", "policy_explore"}) {
      const Json& e = nets.at(key);
      const LogStdBounds bounds = std::string(key) == "policy" ? model.config().policy.log_std
                                                                : model.config().policy.explore_log_std;
      nn::Batch<double, 16> z = array(e.at("input_z")).batch();
      nn::Batch<double, 2> eps = array(e.at("eps")).batch();
      nn::Batch<double, 2> action(2, kB), mean(2, kB), stdev(2, kB);
      nn::BatchRef<double, 2> mean_ref(mean), std_ref(stdev);
      model.sample_policy(z, eps, bounds, action, ws, &mean_ref, &std_ref);
      const std::string k = key;
      check_close(k + " mean_raw", ws.policy_out.leftCols(kB).topRows(2), e.at("mean_raw"));
      check_close(k + " log_std_raw", ws.policy_out.leftCols(kB).bottomRows(2), e.at("log_std_raw"));
      check_close(k + " mean", mean, e.at("mean"));
      check_close(k + " std", stdev, e.at("std"));
      check_close(k + " log_std", stdev.array().log(), e.at("log_std"));
      check_close(k + " action", action, e.at("action"));
      Eigen::MatrixXd log_prob(1, kB), scaled(1, kB);
      for (Index j = 0; j < kB; ++j) {
        double lp = 0;
        for (int i = 0; i < 2; ++i) {
          lp += -0.5 * eps(i, j) * eps(i, j) - std::log(stdev(i, j)) - log_prob_constant;
        }
        log_prob(0, j) = lp;
        scaled(0, j) = scaled_entropy(lp, 2);
      }
      check_close(k + " log_prob", log_prob, e.at("log_prob"));
      check_close(k + " entropy", -log_prob, e.at("entropy"));
      check_close(k + " scaled_entropy", scaled, e.at("scaled_entropy"));
      nn::Batch<double, 2> deterministic(2, kB);
      model.policy_mean(z, deterministic, ws);
      check_close(k + " policy_mean", deterministic, e.at("mean"));
      if (e.contains("trace")) {
        check_trace<Golden::Policy>(model.policy_params().data(), z, e.at("trace"), "policy");
      }
    }
  }
}

TEST_CASE("golden: maths helpers", "[golden][math]") {
  const Json& m = golden().at("math");
  const TwoHot<101> two_hot;
  SECTION("support, symlog, symexp") {
    check_close("support", two_hot.support_array<double>(), m.at("support"));
    for (const char* key : {"symlog", "symexp"}) {
      const test::Array x = array(m.at(key).at("x"));
      Eigen::VectorXd y(x.size());
      for (long i = 0; i < x.size(); ++i) {
        y[i] = std::string(key) == "symlog" ? symlog(x.data[i]) : symexp(x.data[i]);
      }
      check_close(key, y, m.at(key).at("y"));
    }
  }
  SECTION("two-hot encoding") {
    const Json& t = m.at("two_hot");
    const test::Array x = array(t.at("x"));
    Eigen::MatrixXd encoding = Eigen::MatrixXd::Zero(101, x.size());
    Eigen::VectorXd lower(x.size()), upper(x.size());
    for (long i = 0; i < x.size(); ++i) {
      const auto code = two_hot.encode(x.data[i]);
      lower[i] = code.lower;
      upper[i] = code.upper_weight;
      encoding(code.lower, i) += 1.0 - code.upper_weight;
      encoding(code.upper, i) += code.upper_weight;
    }
    check_close("two_hot lower_index", lower, t.at("lower_index"), 0.0, 0.0);
    check_close("two_hot upper_weight", upper, t.at("upper_weight"));
    check_close("two_hot encoding", encoding, t.at("encoding"));
    for (const Json& c : t.at("exact_bin_cases")) {
      const auto code = two_hot.encode(c.at("x").get<double>());
      INFO("exact bin " << c.at("bin").get<int>());
      // A correct rounding may move 1e-15 of mass to the neighbour (atol rule).
      const double at_bin = code.lower == c.at("bin").get<int>() ? 1.0 - code.upper_weight
                                                                 : code.upper_weight;
      CHECK(std::abs(at_bin - 1.0) <= 1e-12);
    }
  }
  SECTION("two-hot decoding and its gradient") {
    const Json& t = m.at("two_hot_inv");
    const Eigen::MatrixXd logits = array(t.at("logits")).batch();
    Eigen::MatrixXd value(1, logits.cols()), grad(101, logits.cols());
    for (Index j = 0; j < logits.cols(); ++j) {
      const Eigen::Matrix<double, 101, 1> col = logits.col(j);
      value(0, j) = two_hot.decode(col);
      auto g = grad.col(j);
      two_hot.decode_gradient(col, g);
    }
    check_close("two_hot_inv value", value, t.at("value"));
    check_close("two_hot_inv grad", grad, t.at("grad_logits_of_sum"));
  }
  SECTION("soft cross-entropy and its gradient") {
    const Json& t = m.at("soft_ce");
    const Eigen::MatrixXd logits = array(t.at("logits")).batch();
    const test::Array target = array(t.at("target"));
    Eigen::MatrixXd loss(1, logits.cols()), grad(101, logits.cols());
    for (Index j = 0; j < logits.cols(); ++j) {
      const Eigen::Matrix<double, 101, 1> col = logits.col(j);
      auto g = grad.col(j);
      loss(0, j) = two_hot.cross_entropy(col, target.data[static_cast<std::size_t>(j)], &g);
    }
    check_close("soft_ce loss", loss, t.at("loss"));
    check_close("soft_ce grad", grad, t.at("grad_logits_of_sum"));
  }
  SECTION("Gaussian KL and its gradients") {
    const Json& t = m.at("kl_normal");
    const auto mu_p = array(t.at("mu_p")), std_p = array(t.at("std_p"));
    const auto mu_q = array(t.at("mu_q")), std_q = array(t.at("std_q"));
    Eigen::VectorXd kl(mu_p.size()), g_mu(mu_p.size()), g_ls(mu_p.size());
    for (long i = 0; i < mu_p.size(); ++i) {
      const double ls = std::log(std_p.data[i]);
      kl[i] = kl_normal(mu_p.data[i], ls, mu_q.data[i], std_q.data[i]);
      g_mu[i] = kl_normal_grad_mu(mu_p.data[i], mu_q.data[i], std_q.data[i]);
      g_ls[i] = kl_normal_grad_log_std(ls, std_q.data[i]);
    }
    check_close("kl", kl, t.at("kl"));
    check_close("kl grad mu", g_mu, t.at("grad_mu_p"));
    check_close("kl grad log std", g_ls, t.at("grad_log_std_p"));
  }
  SECTION("log-std squashing") {
    const Json& t = m.at("log_std_squash");
    const auto s = array(t.at("s_raw"));
    const ModelConfig config;
    Eigen::VectorXd a(s.size()), b(s.size());
    for (long i = 0; i < s.size(); ++i) {
      a[i] = config.policy.log_std.squash(s.data[i]);
      b[i] = config.policy.explore_log_std.squash(s.data[i]);
    }
    check_close("log_std", a, t.at("log_std"));
    check_close("log_std_explore", b, t.at("log_std_explore"));
  }
  SECTION("mish, layer norm, simnorm") {
    nn::Batch<double, 11> mx = array(m.at("mish").at("x")).batch().reshaped(11, 1);
    nn::Mish::forward(mx);
    check_close("mish", mx, m.at("mish").at("y"));

    const Json& ln = m.at("layer_norm");
    nn::Batch<double, 5> lx = array(ln.at("x")).batch();
    nn::Arena<double> lp(10);
    lp << array(ln.at("gain")).batch().reshaped(), array(ln.at("bias")).batch().reshaped();
    nn::Batch<double, 5> ly(5, lx.cols());
    nn::LayerNorm<5>{}.forward<double>(lp.data(), lx, ly);
    check_close("layer_norm", ly, ln.at("y"));

    REQUIRE(m.at("simnorm").at("group").get<int>() == 8);
    nn::Batch<double, 16> sx = array(m.at("simnorm").at("x")).batch();
    nn::SimNorm<8>::forward(sx);
    check_close("simnorm", sx, m.at("simnorm").at("y"));
  }
}

TEST_CASE("golden: running scale cases", "[golden][math]") {
  for (const Json& c : golden().at("math").at("running_scale")) {
    const std::string name = c.at("name").get<std::string>();
    INFO("case " << name);
    RunningScale<double> scale;
    scale.set_value(array(c.at("S_before")).scalar());
    const test::Array x = array(c.at("x"));
    const auto step = scale.update(x.data.data(), x.data.size());
    check_scalar(name + " p5", step.low, c.at("p5"));
    check_scalar(name + " p95", step.high, c.at("p95"));
    check_scalar(name + " range", step.range, c.at("range"), 1e-9);
    check_scalar(name + " clamped", step.clamped, c.at("clamped"));
    check_scalar(name + " S_after", step.after, c.at("S_after"));
    CHECK(step.floor_active == c.at("floor_active").get<bool>());
  }
}

TEST_CASE("golden: one complete update, step by step", "[golden]") {
  Golden learner = golden_learner();
  const auto batch = golden_batch();
  const Json& g = golden();
  const auto eps_td = golden_noise("eps_td");
  const auto eps_pi = golden_noise("eps_pi");

  // TD targets.
  learner.compute_td_targets(batch, eps_td);
  const auto& tr = learner.trace();
  const Json& td = g.at("td_target");
  check_close("true_zs", tr.true_zs, td.at("true_zs"));
  check_close("td policy_mean", tr.td_policy_mean, td.at("policy_mean"));
  check_close("td policy_std", tr.td_policy_std, td.at("policy_std"));
  check_close("td action", tr.td_action, td.at("action"));
  check_close("td reward_logits", tr.td_reward_logits, td.at("reward_logits"));
  check_close("td reward", tr.td_reward, td.at("reward"));
  check_close("td next_z", tr.td_next_z, td.at("next_z"));
  Eigen::MatrixXd target_logits(101, 2 * kH * kB);
  target_logits << tr.td_target_logits[0], tr.td_target_logits[1];
  check_close("td target_v_logits", target_logits, td.at("target_v_logits"));
  const Eigen::MatrixXd members = tr.td_target_members.transpose();  // [2, H·B] row-major
  check_close("td target_v_members", members, td.at("target_v_members"));
  check_close("td target_v_avg", tr.td_target_value, td.at("target_v_avg"));
  check_close("td_targets", tr.td_targets, td.at("td_targets"));

  // Model losses and gradients.
  const Json& mu = g.at("model_update");
  const auto losses = learner.model_forward(batch);
  check_close("zs", tr.zs, mu.at("zs"));
  check_close("consistency_per_step",
              Eigen::Map<const Eigen::VectorXd>(tr.consistency_per_step.data(), kH),
              mu.at("consistency_per_step"));
  check_close("reward_logits", learner.reward_logits(), mu.at("reward_logits"));
  Eigen::MatrixXd value_logits(101, 2 * kH * kB);
  value_logits << learner.value_logits(0), learner.value_logits(1);
  check_close("value_logits", value_logits, mu.at("value_logits"));
  check_close("reward_ce", tr.reward_ce, mu.at("reward_ce"));
  const Eigen::MatrixXd value_ce = tr.value_ce.transpose();
  check_close("value_ce", value_ce, mu.at("value_ce"));
  check_scalar("loss consistency", losses.consistency, mu.at("losses").at("consistency"));
  check_scalar("loss reward", losses.reward, mu.at("losses").at("reward"));
  check_scalar("loss value", losses.value, mu.at("losses").at("value"));
  check_scalar("loss total", losses.total, mu.at("losses").at("total"));

  learner.model_backward(batch);
  check_tensors(learner, mu.at("grads"), true, "model grad");
  const double norm = nn::global_norm<double>({learner.model_grads()});
  check_scalar("model grad_norm", norm, mu.at("grad_norm"));
  check_scalar("model clip_coef", nn::clip_coefficient(norm, 20.0), mu.at("clip_coef"));
  CHECK(mu.at("clip_active").get<bool>() == (nn::clip_coefficient(norm, 20.0) < 1.0));

  SECTION("the clipped variant") {
    const Json& cv = mu.at("clip_variant");
    LearnerConfig config = golden_config();
    config.grad_clip_norm = array(cv.at("grad_clip_norm")).scalar();
    Golden clipped = golden_learner(config);
    clipped.compute_td_targets(batch, eps_td);
    clipped.model_forward(batch);
    clipped.model_backward(batch);
    const double n2 = nn::global_norm<double>({clipped.model_grads()});
    check_scalar("clip_variant clip_coef", nn::clip_coefficient(n2, config.grad_clip_norm), cv.at("clip_coef"));
    CHECK(clipped.apply_model_step() == n2);
    check_tensors(clipped, cv.at("params_after"), false, "clip_variant params_after");
  }

  CHECK(learner.apply_model_step() == norm);
  check_tensors(learner, mu.at("params_after"), false, "model params_after");

  // Policy step on the rollout latents from before the model step.
  const Json& pu = g.at("policy_update");
  check_close("policy zs", tr.zs.leftCols(kH * kB), pu.at("zs"));
  const double loss = learner.policy_forward(tr.zs.leftCols(kH * kB), batch.expert_mean,
                                             batch.expert_std, eps_pi, kB, true);
  check_close("policy mean_raw", learner.policy_outputs().topRows(2), pu.at("mean_raw"));
  check_close("policy log_std_raw", learner.policy_outputs().bottomRows(2), pu.at("log_std_raw"));
  check_close("policy mean", tr.pi_mean, pu.at("mean"));
  check_close("policy log_std", tr.pi_log_std, pu.at("log_std"));
  check_close("policy std", tr.pi_std, pu.at("std"));
  check_close("policy log_prob", tr.log_prob, pu.at("log_prob"));
  check_close("policy scaled_entropy", tr.scaled_entropy, pu.at("scaled_entropy"));
  check_close("policy kl_per_dim", tr.kl_per_dim, pu.at("kl_per_dim"));
  check_close("policy kl", tr.kl, pu.at("kl"));
  const Json& sc = pu.at("scale");
  check_scalar("scale S_before", tr.scale_step.before, sc.at("S_before"));
  check_scalar("scale p5", tr.scale_step.low, sc.at("p5"));
  check_scalar("scale p95", tr.scale_step.high, sc.at("p95"));
  check_scalar("scale range", tr.scale_step.range, sc.at("range"));
  check_scalar("scale clamped", tr.scale_step.clamped, sc.at("clamped"));
  check_scalar("scale S_after", tr.scale_step.after, sc.at("S_after"));
  CHECK(tr.scale_step.floor_active == sc.at("floor_active").get<bool>());
  check_close("policy kl_scaled", tr.kl / learner.scale().value(), pu.at("kl_scaled"));
  check_close("policy per_step", Eigen::Map<const Eigen::VectorXd>(tr.policy_per_step.data(), kH),
              pu.at("per_step"));
  check_scalar("policy loss", loss, pu.at("loss"));

  learner.policy_backward(batch.expert_mean, batch.expert_std, kB);
  check_tensors(learner, pu.at("grads"), true, "policy grad");
  const double pi_norm = nn::global_norm<double>({learner.policy_grads()});
  check_scalar("policy grad_norm", pi_norm, pu.at("grad_norm"));
  check_scalar("policy clip_coef", nn::clip_coefficient(pi_norm, 20.0), pu.at("clip_coef"));
  CHECK(pu.at("clip_active").get<bool>());
  CHECK(learner.apply_policy_step() == pi_norm);
  for (const auto& [key, moments] :
       std::map<std::string, const nn::Arena<double>*>{{"adam_exp_avg", &learner.policy_adam().exp_avg},
                                                       {"adam_exp_avg_sq", &learner.policy_adam().exp_avg_sq}}) {
    for (const auto& t : Golden::Policy::tensors()) {
      check_close("policy " + key + " " + t.name, moments->segment(t.offset, t.size()),
                  column_major(pu.at(key).at("policy." + t.name), t.rows, t.cols));
    }
  }
  check_tensors(learner, pu.at("params_after"), false, "policy params_after");

  learner.update_target();
  check_tensors(learner, g.at("target_update").at("params_after"), false, "target params_after");
}

TEST_CASE("golden: the one-call update gives the same result as the steps", "[golden]") {
  Golden learner = golden_learner();
  const auto eps_td = golden_noise("eps_td");
  const auto eps_pi = golden_noise("eps_pi");
  const auto info = learner.update(golden_batch(), UpdatePhase::training, {.td = &eps_td, .policy = &eps_pi});
  const Json& g = golden();
  CHECK_FALSE(info.skipped);
  CHECK(info.policy_updated);
  check_scalar("update total", info.model.total, g.at("model_update").at("losses").at("total"));
  check_scalar("update model grad norm", info.model_grad_norm, g.at("model_update").at("grad_norm"));
  check_scalar("update policy loss", info.policy_loss, g.at("policy_update").at("loss"));
  check_scalar("update policy grad norm", info.policy_grad_norm, g.at("policy_update").at("grad_norm"));
  check_scalar("update scale", info.scale, g.at("policy_update").at("scale").at("S_after"));
  check_tensors(learner, g.at("model_update").at("params_after"), false, "params_after");
  check_tensors(learner, g.at("policy_update").at("params_after"), false, "policy params_after");
  check_tensors(learner, g.at("target_update").at("params_after"), false, "target params_after");

  SECTION("missing experts read as N(0, 1)") {
    // The golden batch already has the rule applied where expert_missing is set; the
    // same update with NaN there must give the same policy loss.
    Golden again = golden_learner();
    auto batch = golden_batch();
    const test::Array missing = array(g.at("batch").at("expert_missing"));
    for (long i = 0; i < missing.size(); ++i) {
      if (missing.data[i] != 0.0) {
        batch.expert_mean.data()[i] = std::numeric_limits<double>::quiet_NaN();
        batch.expert_std.data()[i] = std::numeric_limits<double>::quiet_NaN();
      }
    }
    const auto info2 = again.update(batch, UpdatePhase::training, {.td = &eps_td, .policy = &eps_pi});
    check_scalar("policy loss with NaN experts", info2.policy_loss, g.at("policy_update").at("loss"));
  }
}

}  // namespace golden_bmpc
