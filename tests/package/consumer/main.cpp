// A downstream project: one network, one gradient step, through the installed package.
#include <bmpc/bmpc.hpp>
#include <cstdio>

int main() {
  using namespace bmpc::nn;
  using Net = Mlp<float, NormedLinear<3, 16>, Linear<16, 1>>;
  Net net;
  bmpc::Rng rng(0);
  Arena<float> params = Net::make_arena(), grads = Net::make_arena();
  net.init(params.data(), rng);
  Batch<float, 3> x = Batch<float, 3>::Ones(3, 4);
  Net::Tape tape;
  const Batch<float, 1> y = net.forward_train(params.data(), x, tape, rng);
  net.backward(params.data(), tape, Batch<float, 1>::Ones(1, 4), grads.data());
  AdamState<float> adam(Net::param_count);
  adam_step<float>(AdamConfig{}, adam, params, grads);
  std::printf("consumer ok: bmpc %d.%d.%d, %ld parameters, y0 = %g\n", bmpc::version_major,
              bmpc::version_minor, bmpc::version_patch, static_cast<long>(Net::param_count),
              static_cast<double>(y(0, 0)));
  return y.allFinite() ? 0 : 1;
}
