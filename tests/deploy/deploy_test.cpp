// Deployment without the trainer: the network policy alone (Policy) and the planner
// over an exported inference model (load_model), from exported files and from training
// checkpoints; what they refuse; and the file format's byte-order mark.

#include <catch2/catch.hpp>

#include <filesystem>
#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <fstream>
#include <string>
#include <vector>

#include "bmpc/agent.hpp"
#include "bmpc/deploy.hpp"
#include "bmpc/env/point_mass.hpp"
#include "support/light_agent.hpp"

using namespace bmpc;
namespace fs = std::filesystem;
using Catch::Matchers::Contains;

namespace {
constexpr Dims kDims = test::kLightDims;

fs::path temp_dir(const std::string& name) {
  const fs::path dir = fs::temp_directory_path() / ("bmpc_deploy_" + name + "_" + std::to_string(::getpid()));
  fs::remove_all(dir);
  fs::create_directories(dir);
  return dir;
}

// A trained light agent (a short run) and the files its trainer wrote.
struct Trained {
  fs::path dir = temp_dir("trained");
  Agent<kDims> agent{test::light_config(), 300};
  Trained() {
    PointMass env;
    TrainerConfig run;
    run.total_steps = 300;
    run.eval_episodes = 0;
    run.output_dir = dir;
    run.task = "point-mass";
    Trainer trainer(agent, env, env, run);
    trainer.run();
  }
  ~Trained() { fs::remove_all(dir); }
};

Trained& trained() {
  static Trained t;
  return t;
}
}  // namespace

TEST_CASE("the deployed policy acts as the agent's network policy", "[deploy]") {
  auto& t = trained();
  REQUIRE(fs::exists(t.dir / "policy.bin"));
  const auto from_export = Policy<kDims>::load(t.dir / "policy.bin");
  const auto from_checkpoint = Policy<kDims>::load(t.dir / "checkpoint.bin");
  Policy<kDims> a = from_export, b = from_checkpoint, c(t.agent.model());
  for (std::uint64_t seed = 0; seed < 5; ++seed) {
    const Observation<4> obs = PointMass{}.reset(seed);
    const auto expected = t.agent.act(obs, {.policy = ActingPolicy::network, .first_step = true, .noise = Noise::none}).action;
    CHECK(a.act(obs) == expected);
    CHECK(b.act(obs) == expected);
    CHECK(c.act(obs) == expected);
  }
  Observation<4> bad = PointMass{}.reset(1);
  bad(0) = std::numeric_limits<float>::quiet_NaN();
  CHECK(a.act(bad).isZero(0));
  CHECK(a.rejected() == 1);
}

TEST_CASE("the deployed policy in bf16 acts within bf16's rounding of the fp32 policy", "[deploy]") {
  auto& t = trained();
  Policy<kDims> fp32(t.agent.model());
  Policy<kDims> bf16(t.agent.model(), nn::Precision::bf16);
  CHECK(bf16.precision() == nn::Precision::bf16);
  Policy<kDims> copy = bf16;  // a copy keeps the precision
  CHECK(copy.precision() == nn::Precision::bf16);
  // The same arithmetic, with the emulated kernel in every layer: the reference.
  using Enc = Policy<kDims>::Encoder;
  using Net = Policy<kDims>::PolicyNet;
  const auto& model = t.agent.model();
  typename Enc::Bf16Layers enc_bf16;
  typename Net::Bf16Layers net_bf16;
  Enc::to_bf16(model.model_params().data(), enc_bf16, nn::Bf16Kernel::emulated);
  Net::to_bf16(model.policy_params().data(), net_bf16, nn::Bf16Kernel::emulated);
  Enc encoder;
  Net net;
  auto enc_ws = encoder.make_workspace(1, nn::Precision::bf16);
  auto net_ws = net.make_workspace(1, nn::Precision::bf16);
  double largest = 0;
  for (std::uint64_t seed = 0; seed < 20; ++seed) {
    const Observation<4> obs = PointMass{}.reset(seed);
    const auto a32 = fp32.act(obs);
    const auto a16 = bf16.act(obs);
    CHECK(copy.act(obs) == a16);
    largest = std::max(largest, static_cast<double>((a16 - a32).cwiseAbs().maxCoeff()));
    nn::Batch<float, kDims.latent> z(kDims.latent, 1);
    nn::Batch<float, 2 * kDims.action> out(2 * kDims.action, 1);
    encoder.forward(model.model_params().data(), obs, z, enc_ws, &enc_bf16);
    net.forward(model.policy_params().data(), z, out, net_ws, &net_bf16);
    Policy<kDims>::Action emulated;
    policy_head::mean_action<kDims.action>(out, emulated);
    // The hardware kernel (where chosen) sums in another order: within fp32 rounding.
    CHECK((a16 - emulated).cwiseAbs().maxCoeff() <= 1e-4f);
  }
  // bf16 keeps 8 significant bits: the actions move, but by little.
  CHECK(largest > 0);
  CHECK(largest < 0.05);
  // What it adds is the bf16 form of every W: half of W's bytes (rows padded to 16, k
  // to even) on the hardware kernel, the rounded fp32 values on the emulated one.
  Eigen::Index added = 0;
  auto add = [&](const auto& layers) {
    for (const auto& w : layers) {
      if (w.empty()) continue;
      added += nn::choose_bf16_kernel() == nn::Bf16Kernel::hardware ? (w.rows() + 15) / 16 * 16 * ((w.cols() + 1) / 2) * 4
                                                                    : w.rows() * w.cols() * 4;
    }
  };
  add(enc_bf16);
  add(net_bf16);
  CHECK(static_cast<Eigen::Index>(bf16.resident_bytes() - fp32.resident_bytes()) == added);
}

TEST_CASE("finite weights whose forward overflows give the zero action, counted", "[deploy]") {
  auto model = trained().agent.model();
  auto& weights = model.policy_params();
  for (Eigen::Index i = 0; i < weights.size(); ++i) weights[i] = (i % 2 == 0 ? 3e38f : -3e38f);
  Policy<kDims> policy(model);
  const Observation<4> obs = PointMass{}.reset(1);
  CHECK(policy.act(obs).isZero(0));
  CHECK(policy.rejected() == 1);
}

TEST_CASE("the exported file is small: the policy holds a fraction of the agent", "[deploy]") {
  auto& t = trained();
  const auto policy = Policy<kDims>::load(t.dir / "policy.bin");
  const std::size_t weights = sizeof(float) * static_cast<std::size_t>(Policy<kDims>::Encoder::param_count +
                                                                       Policy<kDims>::PolicyNet::param_count);
  CHECK(policy.resident_bytes() >= weights);
  CHECK(policy.resident_bytes() < 3 * weights + 16 * 1024);
  // The exported file holds the inference model and its settings, no learner and no buffer.
  CHECK(fs::file_size(t.dir / "policy.bin") < fs::file_size(t.dir / "checkpoint.bin") / 3);
  const io::CheckpointReader exported(t.dir / "policy.bin");
  CHECK(exported.header().kind == io::FileKind::model);
  CHECK_FALSE(exported.has("learner.target_value"));
  CHECK_FALSE(exported.has("buffer.state"));
}

TEST_CASE("a planner over an exported model plans as the agent's planner", "[deploy][planning]") {
  auto& t = trained();
  for (const char* name : {"policy.bin", "checkpoint.bin"}) {
    INFO(name);
    const auto file = load_model<kDims>(t.dir / name);
    CHECK(read_agent_config(io::CheckpointReader(t.dir / name)) == t.agent.config());
    CHECK(file.config == t.agent.config().deploy());
    CHECK(file.model.model_params() == t.agent.model().model_params());
    CHECK(file.model.policy_params() == t.agent.model().policy_params());
    ThreadPool pool(1);
    Mppi planner(file.model, file.config.planner, pool, 1, 99);
    Mppi reference(t.agent.model(), t.agent.config().planner, pool, 1, 99);
    const Observation<4> obs = PointMass{}.reset(3);
    const auto& p = planner.plan(file.model, obs, {.first_step = true, .noise = Noise::none});
    const auto& q = reference.plan(t.agent.model(), obs, {.first_step = true, .noise = Noise::none});
    CHECK(p.action == q.action);
    CHECK(p.value == q.value);
  }
}

TEST_CASE("deployment loaders refuse what they cannot use, with a reason", "[deploy][checkpoint]") {
  auto& t = trained();
  const fs::path dir = temp_dir("refuse");
  SECTION("other sizes") {
    using Small = Policy<PresetSmall<4, 2>>;
    CHECK_THROWS_WITH(Small::load(t.dir / "policy.bin"), Contains("latent=64"));
    CHECK_THROWS_WITH((load_model<PresetSmall<4, 2>>(t.dir / "checkpoint.bin")), Contains("expected float obs=4"));
  }
  SECTION("an exported model is not a training checkpoint") {
    Agent<kDims> agent(test::light_config(), 300);
    CHECK_THROWS_WITH(load_checkpoint(agent, t.dir / "policy.bin"),
                      Contains("it is an exported model, expected a training checkpoint"));
  }
  SECTION("a corrupt or truncated file") {
    fs::copy_file(t.dir / "policy.bin", dir / "cut.bin");
    fs::resize_file(dir / "cut.bin", fs::file_size(dir / "cut.bin") - 9);
    CHECK_THROWS_WITH(Policy<kDims>::load(dir / "cut.bin"), Contains("truncated"));
  }
  SECTION("a file of the other byte order") {
    std::ifstream in(t.dir / "policy.bin", std::ios::binary);
    std::vector<char> bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    std::reverse(bytes.begin() + 12, bytes.begin() + 16);  // the byte-order mark after magic and version
    CHECK_THROWS_WITH(io::CheckpointReader(std::move(bytes), "swapped"),
                      Contains("written on a machine of the other byte order"));
  }
  SECTION("a checkpoint of other model settings") {
    AgentConfig other = test::light_config();
    other.model.policy.log_std.lo = -4.0;
    Agent<kDims> agent(other, 300);
    CHECK_THROWS_WITH(load_checkpoint(agent, t.dir / "checkpoint.bin"),
                      Contains("model settings differ") && Contains("model.log_std_min = -3.0 in the file") &&
                          Contains("model.log_std_min = -4.0 here"));
  }
  SECTION("non-finite weights are not exported") {
    Agent<kDims> agent(test::light_config(), 300);
    agent.model().policy_params()(0) = std::numeric_limits<float>::quiet_NaN();
    CHECK_THROWS_AS(export_policy(agent, dir / "nan.bin"), NumericError);
    CHECK_FALSE(fs::exists(dir / "nan.bin"));
  }
  fs::remove_all(dir);
}

TEST_CASE("a checkpoint records the run's configuration and the task", "[deploy][checkpoint]") {
  auto& t = trained();
  const io::CheckpointReader file(t.dir / "checkpoint.bin");
  CHECK(file.header().sizes() == kDims);
  CHECK(read_agent_config(file) == t.agent.config());
  CHECK(read_trainer_config(file).task == "point-mass");
  CHECK(read_trainer_config(file).total_steps == 300);
  // The run's folder holds the same, as TOML.
  std::ifstream in(t.dir / "config.toml");
  const std::string toml((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  CHECK_THAT(toml, Contains("[agent]\nrecipe = \"bmpc\"\n") && Contains("\nmodel.discount = 0.95\n") &&
                       Contains("[trainer]\ntask = \"point-mass\"\n"));
}

// Files written on one machine act the same on another (docs/deployment.md, "An ARM
// computer"): the host's build writes a policy file, a checkpoint and the actions it
// takes from them; an aarch64 build, under qemu, loads the files and acts. The two are
// run in turn by the ctest test "portable files" of the aarch64 build (tests/CMakeLists.txt),
// with the folder in BMPC_PORTABLE_DIR; hidden, they run nowhere else.
namespace {
fs::path portable_dir() {
  const char* dir = std::getenv("BMPC_PORTABLE_DIR");
  if (dir == nullptr) FAIL("BMPC_PORTABLE_DIR names the folder of the files");
  return dir;
}

// For 8 starts, from a policy file and then a checkpoint: the policy's action, the
// latent, the next latent, the reward and the value that the loaded model computes, as
// a flat list of numbers; the planner plans from the loaded model too. Its actions are
// not compared: MPPI picks elites and then one elite, and where candidates' returns agree
// to rounding (as in this briefly trained model), the rounding decides the pick (the
// planner's action here differs between this machine's libxsmm and Eigen kernels too).
std::vector<float> portable_numbers(const fs::path& dir) {
  std::vector<float> out;
  auto put = [&](const auto& m) { out.insert(out.end(), m.data(), m.data() + m.size()); };
  ThreadPool pool(1);
  for (const char* name : {"policy.bin", "checkpoint.bin"}) {
    auto policy = Policy<kDims>::load(dir / name);
    const auto file = load_model<kDims>(dir / name);
    const auto& model = file.model;
    auto ws = model.make_workspace(1);
    Mppi planner(model, file.config.planner, pool, 1, 99);
    for (std::uint64_t seed = 0; seed < 8; ++seed) {
      const Observation<4> obs = PointMass{}.reset(seed);
      const ActionVector<kDims.action> a = policy.act(obs);
      nn::Batch<float, kDims.latent> z(kDims.latent, 1), z_next(kDims.latent, 1);
      nn::Batch<float, 1> r(1, 1), v(1, 1);
      model.encode(obs, z, ws);
      model.next(z, a, z_next, ws);
      model.reward(z, a, r, ws);
      Rng rng(seed);
      model.value(z_next, v, ws, rng);
      for (const auto* m : {&z, &z_next}) put(*m);
      put(a);
      put(r);
      put(v);
      const auto& plan = planner.plan(model, obs, {.first_step = true, .noise = Noise::none});
      CHECK(plan.action.allFinite());
      CHECK(plan.action.cwiseAbs().maxCoeff() <= 1.0f);
      CHECK(plan.iterations == planner.iterations());
    }
  }
  return out;
}
}  // namespace

TEST_CASE("policy files for another machine are written", "[.portable-write]") {
  const fs::path dir = portable_dir();
  fs::create_directories(dir);
  auto& t = trained();
  for (const char* name : {"policy.bin", "checkpoint.bin"}) {
    fs::copy_file(t.dir / name, dir / name, fs::copy_options::overwrite_existing);
  }
  std::ofstream out(dir / "actions.txt");
  for (const float x : portable_numbers(dir)) out << std::hexfloat << x << '\n';
  REQUIRE(out.good());
}

TEST_CASE("policy files from another machine act the same", "[.portable-check]") {
  const fs::path dir = portable_dir();
  std::ifstream in(dir / "actions.txt");
  REQUIRE(in.good());
  std::vector<float> expected;
  for (std::string line; std::getline(in, line);) expected.push_back(std::strtof(line.c_str(), nullptr));
  const std::vector<float> actual = portable_numbers(dir);
  REQUIRE(!expected.empty());
  REQUIRE(actual.size() == expected.size());
  // Float rounding only: another instruction set contracts other products into FMAs and
  // sums in other orders. Measured: at most 1.2e-7 relative, an x86-64 AVX-512 host with
  // libxsmm against aarch64 NEON with Eigen's kernel; the bound is a hundred times that.
  double worst = 0;
  for (std::size_t i = 0; i < actual.size(); ++i) {
    INFO("number " << i << ": here " << actual[i] << ", on the host " << expected[i]);
    const double diff = std::abs(double(actual[i]) - double(expected[i]));
    worst = std::max(worst, diff / std::max(1.0, std::abs(double(expected[i]))));
    CHECK(diff <= 1e-5 * std::max(1.0, std::abs(double(expected[i]))));
  }
  WARN("largest difference from the host's numbers: " << worst);
}
