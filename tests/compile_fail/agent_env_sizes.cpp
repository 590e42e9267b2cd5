// An agent whose Dims do not match its environment's sizes must be rejected.
#include "bmpc/agent/agent.hpp"
#include "bmpc/env/point_mass.hpp"

#ifdef BMPC_COMPILE_FAIL
constexpr bmpc::Dims kDims{.obs = 5, .action = 2, .latent = 16, .mlp = 8, .enc = 8};
#else
constexpr bmpc::Dims kDims{.obs = 4, .action = 2, .latent = 16, .mlp = 8, .enc = 8};
#endif

int main() { return sizeof(bmpc::Agent<bmpc::PointMass, kDims>) > 0 ? 0 : 1; }
