// The TD-MPC2 recipe against the golden reference values of one complete update
// (tests/data/tdmpc2_tiny.json, written by tools/golden/tdmpc2_tiny.py from
// docs/recipes.md §3; double precision, rtol 1e-9 and atol 1e-12 of each array's largest
// entry): the policy head, the Q-iteration target with its member pair, the Q-ensemble
// value loss, every gradient, the max-Q policy step with its entropy term and Q scale,
// both Adam steps, the clipped policy variant and the Polyak target.

#include <catch2/catch.hpp>

#include <set>

#include "bmpc/agent/config.hpp"
#include "bmpc/learn.hpp"
#include "bmpc/model.hpp"
#include "support/golden.hpp"

using namespace bmpc;
using bmpc::test::array;
using bmpc::test::check_close;
using bmpc::test::check_scalar;
using bmpc::test::Json;
using nn::Index;

// The file's own namespace: the folder's tests compile as one unity file.
namespace golden_tdmpc2 {

constexpr Dims kTinyQ{.obs = 5, .action = 2, .latent = 16, .mlp = 12, .enc = 10, .num_q = 5,
                      .value = ValueInput::state_action};
using Golden = Learner<kTinyQ, double>;
constexpr int kH = 3;
constexpr Index kB = 4;

const Json& g() { return test::tdmpc2_golden(); }

ModelConfig model_config() {
  ModelConfig c;
  c.discount = g().at("config").at("discount").get<double>();
  c.policy = PolicyHead{.kind = HeadKind::tdmpc2, .log_std = {-10.0, 2.0}, .explore_log_std = {-10.0, 2.0}};
  return c;
}

LearnerConfig learner_config() {
  LearnerConfig c;
  c.value_dropout = 0.0;
  c.value_target = ValueTarget::q_min;
  c.objective = PolicyObjective::max_q;
  return c;
}

test::Array column_major(const Json& node, Index rows, Index cols) {
  const Eigen::MatrixXd m = array(node).matrix(rows, cols);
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
  CHECK(seen.size() == params.size());
}

void check_tensors(Golden& learner, const Json& expected, bool gradients, const std::string& what) {
  int compared = 0;
  learner.for_each_tensor([&](const std::string& name, const nn::TensorInfo& t, double* p, double* grad) {
    if (!expected.contains(name)) return;
    const double* data = gradients ? grad : p;
    REQUIRE(data != nullptr);
    check_close(what + " " + name, Eigen::Map<const Eigen::VectorXd>(data, t.size()),
                column_major(expected.at(name), t.rows, t.cols));
    ++compared;
  });
  CHECK(compared == static_cast<int>(expected.size()));
}

Golden golden_learner(LearnerConfig config = learner_config()) {
  Golden learner(model_config(), config, 0);
  load_parameters(learner, g().at("params_init"));
  return learner;
}

TrainingBatch<kTinyQ, double> golden_batch() {
  const Json& b = g().at("batch");
  TrainingBatch<kTinyQ, double> batch;
  batch.resize(kH, kB);
  batch.obs = array(b.at("obs")).batch();
  batch.action = array(b.at("action")).batch();
  batch.reward = array(b.at("reward")).batch();
  batch.terminated.setZero();
  batch.expert_mean.setZero();  // nothing imitates
  batch.expert_std.setOnes();
  return batch;
}

nn::Batch<double, 2> noise(const char* key) { return array(g().at("batch").at(key)).batch(); }
MemberPair pair(const char* key) {
  const auto p = g().at("config").at(key).get<std::vector<int>>();
  return {p[0], p[1]};
}

// The five members of `ensemble` (online or target parameters) at [z; a], decoded: 5 × n.
Eigen::MatrixXd all_members(const Golden& learner, const double* ensemble, const Eigen::MatrixXd& z,
                            const Eigen::MatrixXd& a) {
  nn::Batch<double, 18> za(18, z.cols());
  za << z, a;
  Eigen::MatrixXd out(5, z.cols());
  for (int q = 0; q < 5; ++q) {
    const nn::Batch<double, 101> logits = Golden::Value{}.forward(ensemble + q * Golden::Value::param_count, za);
    learner.model().two_hot().decode_batch(logits, out.row(q));
  }
  return out;
}


TEST_CASE("tdmpc2 golden: the recipe's defaults", "[golden][recipes]") {
  const Json& c = g().at("config");
  const AgentConfig tdmpc2 = apply_recipe(AgentConfig{}, Recipe::tdmpc2);
  CHECK(tdmpc2.model.policy.kind == HeadKind::tdmpc2);
  CHECK(tdmpc2.model.policy.log_std.lo == c.at("log_std_min").get<double>());
  CHECK(tdmpc2.model.policy.log_std.hi == c.at("log_std_max").get<double>());
  CHECK(tdmpc2.learner.value_target == ValueTarget::q_min);
  CHECK(tdmpc2.learner.objective == PolicyObjective::max_q);
  CHECK(tdmpc2.learner.entropy_coef == c.at("entropy_coef").get<double>());
  CHECK(tdmpc2.learner.pi_adam_eps == c.at("pi_adam_eps").get<double>());
  CHECK(recipe_dims(Dims{}, Recipe::tdmpc2).num_q == c.at("num_q").get<int>());
  CHECK(Golden::Value::widths == std::array<int, 4>{18, 12, 12, 101});
}

TEST_CASE("tdmpc2 golden: one complete update, step by step", "[golden][recipes]") {
  Golden learner = golden_learner();
  const auto batch = golden_batch();
  const auto eps_td = noise("eps_td");
  const auto eps_pi = noise("eps_pi");
  const MemberPair pair_td = pair("pair_td"), pair_pi = pair("pair_pi");
  const auto& tr = learner.trace();

  // Value target: r_t + γ min of the pair of target members at (ẑ_{t+1}, a′).
  learner.compute_td_targets(batch, eps_td, &pair_td);
  const Json& td = g().at("td_target");
  check_close("true_zs", tr.true_zs, td.at("true_zs"));
  check_close("td policy mean", tr.td_policy_mean, td.at("policy").at("mean"));
  check_close("td policy std", tr.td_policy_std, td.at("policy").at("std"));
  check_close("td action", tr.td_action, td.at("policy").at("action"));
  const Eigen::MatrixXd members = tr.td_target_members.transpose();  // [5, H·B] row-major
  check_close("td target members", members, td.at("target_q_members"));
  check_close("td target min", tr.td_target_value, td.at("target_q_min"));
  check_close("td_targets", tr.td_targets, td.at("td_targets"));
  CHECK(tr.td_pair == pair_td);

  // Model step: consistency, reward and the Q-ensemble value loss (normaliser H · 5).
  const Json& mu = g().at("model_update");
  const auto losses = learner.model_forward(batch);
  check_close("zs", tr.zs, mu.at("zs"));
  check_close("consistency_per_step", Eigen::Map<const Eigen::VectorXd>(tr.consistency_per_step.data(), kH),
              mu.at("consistency_per_step"));
  check_close("reward_logits", learner.reward_logits(), mu.at("reward_logits"));
  Eigen::MatrixXd value_logits(101, 5 * kH * kB);
  for (int q = 0; q < 5; ++q) value_logits.middleCols(q * kH * kB, kH * kB) = learner.value_logits(q);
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
  CHECK(learner.apply_model_step() == norm);
  check_tensors(learner, mu.at("params_after"), false, "model params_after");

  // Policy step on z_0..z_H (pre-step latents) against the post-step Q, pair averaged.
  const Json& pu = g().at("policy_update");
  check_close("policy zs", tr.zs, pu.at("zs"));
  const double loss = learner.q_policy_forward(tr.zs, eps_pi, kB, true, &pair_pi);
  const Json& head = pu.at("policy");
  check_close("policy mean_raw", learner.policy_outputs().topRows(2), head.at("mean_raw"));
  check_close("policy log_std_raw", learner.policy_outputs().bottomRows(2), head.at("log_std_raw"));
  check_close("policy mean", tr.pi_mean, head.at("mean"));
  check_close("policy log_std", tr.pi_log_std, head.at("log_std"));
  check_close("policy std", tr.pi_std, head.at("std"));
  check_close("policy u", tr.pi_u, head.at("u"));
  check_close("policy action", tr.pi_action, head.at("action"));
  CHECK((tr.pi_u.array().abs() >= 20.0).any());  // the saturating entry
  check_close("policy log_prob_gauss", tr.log_prob, head.at("log_prob_gauss"));
  check_close("policy log_prob", tr.log_prob_c, head.at("log_prob"));
  check_close("policy entropy", -tr.log_prob_c, head.at("entropy"));
  check_close("policy scaled_entropy", tr.scaled_entropy, head.at("scaled_entropy"));
  const Eigen::MatrixXd q_all =
      all_members(learner, learner.model().value_params(0), tr.zs, tr.pi_action).transpose();
  check_close("policy q_members (post-step)", q_all, pu.at("q_members"));
  check_close("policy q_avg", tr.q, pu.at("q_avg"));
  CHECK(tr.pair == pair_pi);
  const Json& sc = pu.at("scale");
  check_scalar("scale S_before", tr.scale_step.before, sc.at("S_before"));
  check_scalar("scale p5", tr.scale_step.low, sc.at("p5"));
  check_scalar("scale p95", tr.scale_step.high, sc.at("p95"));
  check_scalar("scale range", tr.scale_step.range, sc.at("range"));
  check_scalar("scale S_after", tr.scale_step.after, sc.at("S_after"));
  CHECK(tr.scale_step.floor_active == sc.at("floor_active").get<bool>());
  CHECK_FALSE(tr.scale_step.floor_active);  // the Q range exceeds 1: the scale divides
  check_close("policy per_step", Eigen::Map<const Eigen::VectorXd>(tr.policy_per_step.data(), kH + 1),
              pu.at("per_step"));
  check_scalar("policy loss", loss, pu.at("loss"));
  learner.q_policy_backward(kB);
  check_tensors(learner, pu.at("grads"), true, "policy grad");
  const double pi_norm = nn::global_norm<double>({learner.policy_grads()});
  check_scalar("policy grad_norm", pi_norm, pu.at("grad_norm"));
  check_scalar("policy clip_coef", nn::clip_coefficient(pi_norm, 20.0), pu.at("clip_coef"));
  CHECK(pu.at("clip_active").get<bool>());

  SECTION("the clipped policy variant") {
    const Json& cv = pu.at("clip_variant");
    LearnerConfig config = learner_config();
    config.pi_grad_clip_norm = cv.at("grad_clip_norm").get<double>();
    Golden clipped = golden_learner(config);
    clipped.compute_td_targets(batch, eps_td, &pair_td);
    clipped.model_forward(batch);
    clipped.model_backward(batch);
    clipped.apply_model_step();
    clipped.q_policy_forward(clipped.trace().zs, eps_pi, kB, true, &pair_pi);
    clipped.q_policy_backward(kB);
    check_scalar("clip_variant coef", nn::clip_coefficient(pi_norm, config.pi_grad_clip_norm), cv.at("clip_coef"));
    clipped.apply_policy_step();
    check_tensors(clipped, cv.at("params_after"), false, "clip_variant params_after");
  }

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
  check_tensors(learner, g().at("target_update").at("params_after"), false, "target params_after");
}

TEST_CASE("tdmpc2 golden: the one-call update gives the same result as the steps", "[golden][recipes]") {
  Golden learner = golden_learner();
  const auto eps_td = noise("eps_td");
  const auto eps_pi = noise("eps_pi");
  const MemberPair pair_td = pair("pair_td"), pair_pi = pair("pair_pi");
  // Pretraining is a full update for a max-Q policy (docs/recipes.md §3.8).
  const UpdatePhase phase = GENERATE(UpdatePhase::training, UpdatePhase::pretraining);
  const auto info =
      learner.update(golden_batch(), phase, {.td = &eps_td, .policy = &eps_pi, .pair_td = &pair_td, .pair_pi = &pair_pi});
  CHECK_FALSE(info.skipped);
  CHECK(info.policy_updated);
  check_scalar("update total", info.model.total, g().at("model_update").at("losses").at("total"));
  check_scalar("update policy loss", info.policy_loss, g().at("policy_update").at("loss"));
  check_scalar("update scale", info.scale, g().at("policy_update").at("scale").at("S_after"));
  check_tensors(learner, g().at("model_update").at("params_after"), false, "params_after");
  check_tensors(learner, g().at("policy_update").at("params_after"), false, "policy params_after");
  check_tensors(learner, g().at("target_update").at("params_after"), false, "target params_after");
}

}  // namespace golden_tdmpc2
