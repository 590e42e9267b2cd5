// Tutorial: bind your own system to bmpc and train BMPC on it (walked through in
// docs/tutorial.md). The system here is a DC-motor position servo written from its
// equations; replace `DcMotorServo` with a wrapper around your simulator or robot.
//
//   bmpc_custom_env [--steps N] [--out DIR] [--light]
//
// --light plans with 64 samples and 2 iterations, updates on batches of 32 and
// evaluates one episode: a quick check that the wiring works (the test suite runs it
// so), not a setting to learn with.

#include "command_line.hpp"
#include <bmpc/bmpc.hpp>
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <exception>
#include <string>

// Step 1: the environment. Compile-time sizes, a seeded reset and a step; that is all
// bmpc::Environment asks for (docs/environment.md).
class DcMotorServo {
 public:
  static constexpr int obs_dim = 4;     // angle error, speed, current, target angle
  static constexpr int action_dim = 1;  // voltage command in [-1, 1] (±12 V)

  bmpc::Observation<obs_dim> reset(std::uint64_t seed) {
    bmpc::Rng rng(seed);
    theta_ = 0.0;
    omega_ = 0.0;
    current_ = 0.0;
    target_ = 2.0 * rng.uniform() - 1.0;  // a new set point in [-1, 1] rad per episode
    return observe();
  }

  bmpc::StepResult<obs_dim> step(const bmpc::ActionVector<action_dim>& action) {
    // The classic armature-controlled motor, J ω' = K i - b ω and L i' = V - R i - K ω,
    // integrated with 10 Euler sub-steps of 2 ms per 20 ms control step.
    const double volts = 12.0 * std::clamp(static_cast<double>(action(0)), -1.0, 1.0);
    for (int k = 0; k < 10; ++k) {
      const double domega = (kTorque * current_ - kFriction * omega_) / kInertia;
      const double dcurrent = (volts - kResistance * current_ - kTorque * omega_) / kInductance;
      omega_ += kDt * domega;
      current_ += kDt * dcurrent;
      theta_ += kDt * omega_;
    }
    bmpc::StepResult<obs_dim> out;
    out.observation = observe();
    const double error = theta_ - target_;
    out.reward = std::exp(-error * error / 0.02);  // dense, in (0, 1]
    return out;
  }

 private:
  static constexpr double kInertia = 0.01, kFriction = 0.1, kTorque = 0.5, kResistance = 1.0,
                          kInductance = 0.05, kDt = 0.002;

  bmpc::Observation<obs_dim> observe() const {
    bmpc::Observation<obs_dim> o;
    o << static_cast<float>(theta_ - target_), static_cast<float>(0.1 * omega_), static_cast<float>(0.1 * current_),
        static_cast<float>(target_);
    return o;
  }

  double theta_ = 0, omega_ = 0, current_ = 0, target_ = 0;
};

// Step 2: episodes. BMPC learns from whole episodes; the servo never ends one, so the
// agent's episode length (step 4) is its time limit: 100 control steps, 2 s.
using Servo = DcMotorServo;
static_assert(bmpc::Environment<Servo>);

// Step 3: the sizes. A preset fixes the network widths; the observation and action
// sizes come from the environment, and a mismatch does not compile.
constexpr bmpc::Dims kDims = bmpc::PresetSmall<Servo::obs_dim, Servo::action_dim>;

int main(int argc, char** argv) try {
  long steps = 5000;
  bool light = false;
  std::string out = "out/custom_env";
  CLI::App app{"Trains BMPC on a new environment written in this file: a motor servo."};
  app.add_option("--steps", steps, "agent steps")->capture_default_str()->check(CLI::Range(1L, 1L << 40));
  app.add_option("--out", out, "output folder")->capture_default_str();
  app.add_flag("--light", light, "a light planner and batch: a quick check of the wiring, not for learning");
  if (const int code = examples::parse_command_line(app, argc, argv); code >= 0) return code;

  // Step 4: the agent. Every default is docs/algorithm.md's; only what depends on the
  // task is set here (the episode length sets the discount, the seed phase and the
  // trainer's time limit). The planner and the learner share two threads.
  bmpc::AgentConfig config;
  config.episode_length = 100;
  config.seed_steps = 500;
  if (light) {
    config.planner.num_samples = 64;
    config.planner.num_elites = 8;
    config.planner.num_pi_trajs = 4;
    config.planner.iterations = 2;
    config.batch_size = 32;
  }
  bmpc::ThreadPool pool(2);
  bmpc::Agent<kDims> agent(config, steps, pool);

  // Step 5: train. Progress on the terminal, metrics.csv and checkpoint.bin in `out`.
  Servo train_env, eval_env;
  bmpc::TrainerConfig run;
  run.total_steps = steps;
  run.eval_every = 2500;
  run.eval_episodes = light ? 1 : 5;
  run.output_dir = out;
  bmpc::Trainer trainer(agent, train_env, eval_env, run);
  bmpc::ProgressLine progress(stdout);
  trainer.add_observer(progress);
  trainer.run();

  // Step 6: deploy. The network policy alone, loaded from the exported file the trainer
  // wrote beside its checkpoint: one encoder and one policy forward per step.
  auto policy = bmpc::Policy<kDims>::load(trainer.policy_path());
  auto obs = eval_env.reset(123);
  double total = 0;
  for (int t = 0; t < 100; ++t) {
    const auto& action = policy.act(obs);
    const auto r = eval_env.step(action);
    obs = r.observation;
    total += r.reward;
  }
  std::printf("network policy on a new set point: return %.1f of 100\n", total);
  return 0;
} catch (const std::exception& e) {
  std::fprintf(stderr, "error: %s\n", e.what());
  return examples::kExitError;
}
