#pragma once
// The agent the checkpoint fuzzer loads into and the seed program saves: the point mass
// with the smallest sizes that still have every section (Variant 1's Q ensemble and two
// policies, and an episodic model's termination head), so that inputs stay short.

#include "bmpc/agent.hpp"
#include "bmpc/env/point_mass.hpp"

namespace fuzz {

inline constexpr bmpc::Dims kDims = bmpc::recipe_dims(
    bmpc::Dims{.obs = 4, .action = 2, .latent = 8, .mlp = 8, .enc = 8, .num_bins = 5}, bmpc::Recipe::variant1);
inline constexpr long kSteps = 200;  // run length: 4 episodes of 50 steps
using FuzzAgent = bmpc::Agent<kDims>;

inline bmpc::AgentConfig config() {
  bmpc::AgentConfig c;
  c.episode_length = 50;
  c.seed_steps = 100;
  c.batch_size = 8;
  c.reanalyze_batch_size = 2;
  c.planner.num_samples = 16;
  c.planner.num_elites = 4;
  c.planner.num_pi_trajs = 2;
  c.planner.iterations = 2;
  c = bmpc::apply_recipe(c, bmpc::Recipe::variant1);
  c.model.episodic = true;
  return c;
}

inline bmpc::io::FileHeader header() { return bmpc::io::FileHeader::of(bmpc::io::FileKind::checkpoint, kDims, sizeof(float)); }

}  // namespace fuzz
