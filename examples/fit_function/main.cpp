// Fits a network of the building blocks of docs/algorithm.md §1.1 to a 2-D function with Adam and
// global-norm clipping, printing the training and held-out loss as it goes.
//
//   bmpc_fit_function [--steps N] [--batch B] [--seed S]

#include "command_line.hpp"
#include <bmpc/bmpc.hpp>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <string>

namespace {

using namespace bmpc::nn;
using Net = Mlp<float, NormedLinear<2, 64>, NormedLinear<64, 64>, Linear<64, 1>>;

// The target: a smooth bump with a ripple, on [-1, 1]².
float target(float x, float y) {
  return std::sin(3.0f * x) * std::cos(2.0f * y) + 0.5f * std::exp(-4.0f * (x * x + y * y));
}

void sample(bmpc::Rng& rng, Batch<float, 2>& x, Batch<float, 1>& t) {
  for (Index j = 0; j < x.cols(); ++j) {
    x(0, j) = static_cast<float>(2.0 * rng.uniform() - 1.0);
    x(1, j) = static_cast<float>(2.0 * rng.uniform() - 1.0);
    t(0, j) = target(x(0, j), x(1, j));
  }
}

}  // namespace

int main(int argc, char** argv) {
  long steps = 3000, batch = 256, seed = 1;
  CLI::App app{"Fits a small MLP to a 2-D function with the library's layers, backprop and Adam."};
  app.add_option("--steps", steps, "Adam steps")->capture_default_str()->check(CLI::Range(1L, 1L << 40));
  app.add_option("--batch", batch, "samples per step")->capture_default_str()->check(CLI::Range(1L, 1L << 20));
  app.add_option("--seed", seed, "seed of the data and the initialisation")->capture_default_str()
      ->check(CLI::Range(0L, 1L << 40));
  if (const int code = examples::parse_command_line(app, argc, argv); code >= 0) return code;

  Net net;
  bmpc::Rng rng(static_cast<std::uint64_t>(seed));
  Arena<float> params = Net::make_arena(), grads = Net::make_arena();
  net.init(params.data(), rng, InitOptions{.std = 0.5});
  AdamState<float> adam(Net::param_count);
  const AdamConfig adam_config{.lr = 3e-3};

  Batch<float, 2> test_x(2, 2048), x(2, batch);
  Batch<float, 1> test_t(1, 2048), t(1, batch), dy(1, batch);
  sample(rng, test_x, test_t);
  auto test_loss = [&] { return (net.forward(params.data(), test_x) - test_t).squaredNorm() / 2048; };

  std::printf("fitting a %ld-parameter network (2 -> 64 -> 64 -> 1) for %ld steps, batch %ld\n",
              static_cast<long>(Net::param_count), steps, batch);
  std::printf("initial test loss %.5f\n", static_cast<double>(test_loss()));
  Net::Tape tape;
  const auto start = std::chrono::steady_clock::now();
  for (long step = 1; step <= steps; ++step) {
    sample(rng, x, t);
    const auto& y = net.forward_train(params.data(), x, tape, rng);
    dy = (2.0f / static_cast<float>(batch)) * (y - t);  // d/dy of the mean squared error
    grads.setZero();
    net.backward(params.data(), tape, dy, grads.data());
    const float norm = clip_grad_norm<float>({grads}, 20.0f);
    adam_step<float>(adam_config, adam, params, grads);
    if (step % (steps / 10 > 0 ? steps / 10 : 1) == 0 || step == steps) {
      const double seconds =
          std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
      std::printf("step %6ld/%ld  train %.5f  test %.5f  |g| %.3f  %.0f steps/s\n", step, steps,
                  static_cast<double>((y - t).squaredNorm() / static_cast<float>(batch)),
                  static_cast<double>(test_loss()), static_cast<double>(norm),
                  static_cast<double>(step) / seconds);
      std::fflush(stdout);
    }
  }
  std::printf("final test loss %.5f\n", static_cast<double>(test_loss()));
  return 0;
}
