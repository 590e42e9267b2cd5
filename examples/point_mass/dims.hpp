#pragma once
// The network sizes of the point-mass example: its checkpoints load into any program
// built with the same sizes (bmpc_deploy --preset point_mass).

#include <bmpc/core/dims.hpp>

namespace examples {
inline constexpr bmpc::Dims point_mass_dims{.obs = 4, .action = 2, .latent = 32, .mlp = 64, .enc = 32};
}  // namespace examples
