#pragma once
// The model presets the programs offer, by name. `cpu` is sized so that a 100k-step
// cartpole-swingup run with the default planning and reanalysis fits an afternoon on two
// cores (docs/results.md); the others are the library's presets.

#include <bmpc/core/dims.hpp>

namespace programs {

template <int Obs, int Action>
inline constexpr bmpc::Dims PresetCpu{.obs = Obs, .action = Action, .latent = 32, .mlp = 64, .enc = 64};

}  // namespace programs
