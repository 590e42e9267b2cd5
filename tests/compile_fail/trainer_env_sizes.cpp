// A trainer whose environment's sizes differ from the agent's Dims must be rejected.
#include "bmpc/agent/trainer.hpp"
#include "bmpc/env/point_mass.hpp"

#ifdef BMPC_COMPILE_FAIL
constexpr bmpc::Dims kDims{.obs = 5, .action = 2, .latent = 16, .mlp = 8, .enc = 8};
#else
constexpr bmpc::Dims kDims{.obs = 4, .action = 2, .latent = 16, .mlp = 8, .enc = 8};
#endif

int main() { return sizeof(bmpc::Trainer<bmpc::PointMass, kDims>) > 0 ? 0 : 1; }
