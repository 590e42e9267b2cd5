// Planning through a hand-written model (docs/planning-models.md): MPPI over the known
// dynamics of a double integrator (a mass on a rail, pushed by a bounded force), at a
// fixed control rate, with no learning at all. The model's terminal value is the
// discounted LQR cost-to-go, and a PD controller fills the planner's policy slots.
//
//   bmpc_hand_model [--steps N] [--rate HZ] [--threads T]
//
// It prints the closed-loop cost of the planner next to the LQR controller's (clipped
// to the same force bound) and the planner's latency against the control period.

#include "command_line.hpp"
#include <bmpc/planning/mppi.hpp>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <exception>
#include <string>
#include <thread>
#include <vector>

namespace {

using bmpc::nn::BatchRef;
using bmpc::nn::ConstBatchRef;
using bmpc::nn::Index;

constexpr double kDt = 0.05;        // seconds per control step (20 Hz physics of the plan)
constexpr double kForce = 2.0;      // |u| ≤ 2 N on a 1 kg mass; actions in [-1, 1] scale to it
constexpr double kDiscount = 0.99;  // per step
// Stage cost p² + 0.1 v² + 0.01 u², as a reward (its negative).
constexpr double kQp = 1.0, kQv = 0.1, kR = 0.01;

// x_{t+1} = A x_t + B u_t for x = (p, v), u in newtons.
struct Linear {
  double a[2][2] = {{1.0, kDt}, {0.0, 1.0}};
  double b[2] = {0.5 * kDt * kDt, kDt};
};

// The discounted LQR solution by value iteration of the Riccati equation: the cost-to-go
// x' P x and the gain u = -K x.
struct Lqr {
  double p[2][2] = {{kQp, 0}, {0, kQv}};
  double k[2] = {0, 0};
  Lqr() {
    const Linear m;
    for (int it = 0; it < 5000; ++it) {
      // With γ: P = Q + γ Aᵀ P A - γ² Aᵀ P B (R + γ Bᵀ P B)⁻¹ Bᵀ P A.
      double pb[2] = {p[0][0] * m.b[0] + p[0][1] * m.b[1], p[1][0] * m.b[0] + p[1][1] * m.b[1]};
      const double s = kR + kDiscount * (m.b[0] * pb[0] + m.b[1] * pb[1]);
      double pa[2][2], bpa[2];
      for (int i = 0; i < 2; ++i) {
        for (int j = 0; j < 2; ++j) pa[i][j] = p[i][0] * m.a[0][j] + p[i][1] * m.a[1][j];
      }
      for (int j = 0; j < 2; ++j) bpa[j] = m.b[0] * pa[0][j] + m.b[1] * pa[1][j];
      double next[2][2];
      for (int i = 0; i < 2; ++i) {
        for (int j = 0; j < 2; ++j) {
          const double apa = m.a[0][i] * pa[0][j] + m.a[1][i] * pa[1][j];
          next[i][j] = (i == j ? (i == 0 ? kQp : kQv) : 0.0) + kDiscount * apa -
                       kDiscount * kDiscount * bpa[i] * bpa[j] / s;
        }
      }
      for (int j = 0; j < 2; ++j) k[j] = kDiscount * bpa[j] / s;
      std::copy(&next[0][0], &next[0][0] + 4, &p[0][0]);
    }
  }
};

// The planning model: the latent is the state itself; actions in [-1, 1] are forces
// of ±kForce. Every member works on a batch of columns and allocates nothing.
struct DoubleIntegrator {
  using Scalar = double;
  static constexpr int obs_dim = 2, action_dim = 1, latent_dim = 2;
  struct Workspace {};

  Linear m;
  Lqr lqr;

  Workspace make_workspace(Index) const { return {}; }
  double discount() const { return kDiscount; }
  void encode(ConstBatchRef<double, 2> obs, BatchRef<double, 2> z, Workspace&) const { z = obs; }
  void next(ConstBatchRef<double, 2> z, ConstBatchRef<double, 1> a, BatchRef<double, 2> z_next, Workspace&) const {
    for (Index j = 0; j < z.cols(); ++j) {
      const double u = kForce * a(0, j), p = z(0, j), v = z(1, j);
      z_next(0, j) = m.a[0][0] * p + m.a[0][1] * v + m.b[0] * u;
      z_next(1, j) = m.a[1][0] * p + m.a[1][1] * v + m.b[1] * u;
    }
  }
  void reward(ConstBatchRef<double, 2> z, ConstBatchRef<double, 1> a, BatchRef<double, 1> r, Workspace&) const {
    for (Index j = 0; j < z.cols(); ++j) {
      const double u = kForce * a(0, j);
      r(0, j) = -(kQp * z(0, j) * z(0, j) + kQv * z(1, j) * z(1, j) + kR * u * u);
    }
  }
  // The terminal value: minus the LQR cost-to-go from z_H.
  void value(ConstBatchRef<double, 2> z, BatchRef<double, 1> v, Workspace&, bmpc::Rng&) const {
    for (Index j = 0; j < z.cols(); ++j) {
      const double p = z(0, j), w = z(1, j);
      v(0, j) = -(lqr.p[0][0] * p * p + 2 * lqr.p[0][1] * p * w + lqr.p[1][1] * w * w);
    }
  }
  // Optional: a prior for the policy slots, the LQR gain plus a little noise.
  void policy(ConstBatchRef<double, 2> z, ConstBatchRef<double, 1> eps, bmpc::PolicyQuery, BatchRef<double, 1> a,
              Workspace&) const {
    for (Index j = 0; j < z.cols(); ++j) {
      const double u = -(lqr.k[0] * z(0, j) + lqr.k[1] * z(1, j)) / kForce;
      a(0, j) = std::clamp(u + 0.1 * eps(0, j), -1.0, 1.0);
    }
  }
};
static_assert(bmpc::check_planning_model<DoubleIntegrator>());

double stage_cost(double p, double v, double u) { return kQp * p * p + kQv * v * v + kR * u * u; }

}  // namespace

int main(int argc, char** argv) try {
  long steps = 100;
  double rate = 50.0;
  int threads = 1;
  CLI::App app{"MPPI over a hand-written model: a double integrator with an LQR terminal value."};
  app.add_option("--steps", steps, "control steps")->capture_default_str()->check(CLI::Range(1L, 1L << 40));
  app.add_option("--rate", rate, "control rate in Hz")->capture_default_str()->check(CLI::PositiveNumber);
  app.add_option("--threads", threads, "planner threads")->capture_default_str()->check(CLI::Range(1, 256));
  if (const int code = examples::parse_command_line(app, argc, argv); code >= 0) return code;

  const DoubleIntegrator model;
  bmpc::MppiConfig config;
  config.horizon = 10;  // the planner looks 0.5 s ahead; the LQR value covers the rest
  bmpc::ThreadPool pool(threads);
  bmpc::Mppi planner(model, config, pool, 1, 1);

  // Closed loop from rest at p = 1 m: the planner, then the clipped LQR controller.
  const auto period = std::chrono::duration_cast<std::chrono::steady_clock::duration>(std::chrono::duration<double>(1.0 / rate));
  double p = 1.0, v = 0.0, cost_mpc = 0.0, worst_us = 0.0, discount = 1.0;
  long late = 0;
  Eigen::Matrix<double, 2, 1> obs;
  auto next = std::chrono::steady_clock::now() + period;
  for (long t = 0; t < steps; ++t) {
    obs << p, v;
    const auto start = std::chrono::steady_clock::now();
    const auto& plan = planner.plan(model, obs, {.first_step = t == 0, .noise = bmpc::Noise::none, .budget = period * 9 / 10});
    const auto done = std::chrono::steady_clock::now();
    worst_us = std::max(worst_us, std::chrono::duration<double, std::micro>(done - start).count());
    const double u = kForce * plan.action(0);
    cost_mpc += discount * stage_cost(p, v, u);
    discount *= kDiscount;
    const double p_next = p + kDt * v + 0.5 * kDt * kDt * u;
    v += kDt * u;
    p = p_next;
    if (done > next) {
      ++late;
      next = done + period;
    } else {
      std::this_thread::sleep_until(next);
      next += period;
    }
  }
  const double final_mpc = std::abs(p);

  p = 1.0;
  v = 0.0;
  discount = 1.0;
  double cost_lqr = 0.0;
  for (long t = 0; t < steps; ++t) {
    const double u = std::clamp(-(model.lqr.k[0] * p + model.lqr.k[1] * v), -kForce, kForce);
    cost_lqr += discount * stage_cost(p, v, u);
    discount *= kDiscount;
    const double p_next = p + kDt * v + 0.5 * kDt * kDt * u;
    v += kDt * u;
    p = p_next;
  }
  std::printf("double integrator from p = 1 m, %ld steps at %.0f Hz (horizon %d, %d samples, %d iterations)\n", steps,
              rate, config.horizon, config.num_samples, planner.iterations());
  std::printf("discounted cost: MPPI %.4f, clipped LQR %.4f; final |p|: MPPI %.4f m, LQR %.4f m\n", cost_mpc, cost_lqr,
              final_mpc, std::abs(p));
  std::printf("planner latency: worst %.0f us of a %.0f us period, %ld late steps\n", worst_us, 1e6 / rate, late);
  return 0;
} catch (const std::exception& e) {
  std::fprintf(stderr, "error: %s\n", e.what());
  return examples::kExitError;
}
