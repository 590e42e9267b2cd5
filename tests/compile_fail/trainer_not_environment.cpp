// A trainer over a type that is not an environment must be rejected with a sentence.
#include "bmpc/agent/trainer.hpp"
#include "bmpc/env/point_mass.hpp"

struct NotAnEnvironment {
  static constexpr int obs_dim = 4;
  static constexpr int action_dim = 2;
  bmpc::Observation<4> reset(std::uint64_t);
  // no step()
};

constexpr bmpc::Dims kDims{.obs = 4, .action = 2, .latent = 16, .mlp = 8, .enc = 8};
#ifdef BMPC_COMPILE_FAIL
using Env = NotAnEnvironment;
#else
using Env = bmpc::PointMass;
#endif

int main() { return sizeof(bmpc::Trainer<Env, kDims>) > 0 ? 0 : 1; }
