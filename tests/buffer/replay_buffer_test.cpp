// Replay buffer invariants: episode boundaries, ring eviction, alignment, write-back.

#include <catch2/catch.hpp>

#include <set>

#include "bmpc/buffer/replay_buffer.hpp"

using namespace bmpc;
using nn::Index;

namespace {
constexpr Dims kDims{.obs = 3, .action = 2, .latent = 8, .mlp = 8, .enc = 8};
using Buffer = ReplayBuffer<3, 2>;

// Episode `id` of `steps` steps: obs = (id, t, 0); the step into record t has action
// (id, t), reward 100·id + t and expert mean (t, -t), std 0.5 — except in the seed
// episodes (id < 2), whose experts are missing.
Episode<3, 2> make_episode(int id, int steps) {
  Episode<3, 2> e;
  e.begin(Eigen::Vector3f(static_cast<float>(id), 0.0f, 0.0f));
  const float nan = std::numeric_limits<float>::quiet_NaN();
  for (int t = 1; t <= steps; ++t) {
    const bool seed = id < 2;
    e.append(Eigen::Vector3f(static_cast<float>(id), static_cast<float>(t), 0.0f),
             Eigen::Vector2f(static_cast<float>(id), static_cast<float>(t)), 100.0f * id + t,
             seed ? Eigen::Vector2f(nan, nan) : Eigen::Vector2f(static_cast<float>(t), -static_cast<float>(t)),
             seed ? Eigen::Vector2f(nan, nan) : Eigen::Vector2f(0.5f, 0.5f), seed ? nan : 10.0f * t);
  }
  return e;
}
}  // namespace

TEST_CASE("sampled windows stay inside one episode and align entries with observations", "[buffer]") {
  Buffer buffer(1000);
  for (int id = 0; id < 6; ++id) buffer.add(make_episode(id, 4 + id));  // different lengths
  Rng rng(3);
  TrainingBatch<kDims, float> batch;
  Eigen::Matrix<Index, Eigen::Dynamic, Eigen::Dynamic> records;
  std::set<int> starts;
  for (int round = 0; round < 50; ++round) {
    buffer.sample(3, 64, rng, batch, records);
    for (Index b = 0; b < 64; ++b) {
      const float id = batch.obs(0, b);
      const float t0 = batch.obs(1, b);
      starts.insert(static_cast<int>(t0));
      for (int t = 0; t <= 3; ++t) {
        REQUIRE(batch.obs(0, t * 64 + b) == id);       // never crosses an episode boundary
        REQUIRE(batch.obs(1, t * 64 + b) == t0 + t);  // consecutive records
      }
      for (int t = 0; t < 3; ++t) {
        const Index j = t * 64 + b;
        // a_t, r_t and the expert for o_t come from record t + 1.
        REQUIRE(batch.action(0, j) == id);
        REQUIRE(batch.action(1, j) == t0 + t + 1);
        REQUIRE(batch.reward(0, j) == 100.0f * id + t0 + t + 1);
        if (id < 2) {  // missing experts read as N(0, 1)
          REQUIRE(batch.expert_mean(0, j) == 0.0f);
          REQUIRE(batch.expert_std(0, j) == 1.0f);
        } else {
          REQUIRE(batch.expert_mean(0, j) == t0 + t + 1);
          REQUIRE(batch.expert_std(1, j) == 0.5f);
        }
      }
    }
  }
  CHECK(starts.count(0) == 1);  // a window may start at the reset record
}

TEST_CASE("a full ring evicts whole old episodes and wraps around", "[buffer]") {
  Buffer buffer(25);  // 11 records per episode of 10 steps
  buffer.add(make_episode(0, 10));
  buffer.add(make_episode(1, 10));
  CHECK(buffer.size() == 22);
  buffer.add(make_episode(2, 10));  // needs 11 more: episode 0 goes
  CHECK(buffer.num_episodes() == 2);
  CHECK(buffer.episodes().front().id == 1);
  CHECK(buffer.size() == 22);
  CHECK(buffer.episodes().back().start == 22);  // wraps: 22, 23, 24, 0, …, 7
  buffer.add(make_episode(3, 10));
  CHECK(buffer.episodes().front().id == 2);
  Rng rng(1);
  TrainingBatch<kDims, float> batch;
  Eigen::Matrix<Index, Eigen::Dynamic, Eigen::Dynamic> records;
  for (int round = 0; round < 20; ++round) {
    buffer.sample(3, 32, rng, batch, records);
    for (Index b = 0; b < 32; ++b) {
      const float id = batch.obs(0, b);
      REQUIRE((id == 2.0f || id == 3.0f));  // evicted episodes are never sampled
      for (int t = 0; t <= 3; ++t) REQUIRE(batch.obs(0, t * 32 + b) == id);
    }
  }
  CHECK_THROWS_AS(buffer.add(make_episode(9, 30)), SizeError);  // larger than the ring
}

TEST_CASE("reanalysis write-back lands in the right record", "[buffer]") {
  Buffer buffer(100);
  buffer.add(make_episode(3, 8));
  Rng rng(2);
  TrainingBatch<kDims, float> batch;
  Eigen::Matrix<Index, Eigen::Dynamic, Eigen::Dynamic> records;
  buffer.sample(3, 1, rng, batch, records);
  // The expert for o_1 lives in the record of o_2.
  buffer.write_expert(records(2, 0), Eigen::Vector2f(0.25f, -0.75f), Eigen::Vector2f(0.1f, 0.2f), 7.0f);
  CHECK(buffer.expert_mean(records(2, 0)) == Eigen::Vector2f(0.25f, -0.75f));
  CHECK(buffer.expert_value(records(2, 0)) == 7.0f);
  TrainingBatch<kDims, float> again;
  for (int i = 0; i < 200; ++i) {
    buffer.sample(3, 1, rng, again, records);
    for (int t = 0; t < 3; ++t) {
      if (again.obs(1, t) == batch.obs(1, 1)) {  // o_t is that observation
        CHECK(again.expert_mean(0, t) == 0.25f);
        CHECK(again.expert_std(1, t) == 0.2f);
      }
    }
  }
  CHECK_THROWS_AS(buffer.write_expert(100, Eigen::Vector2f::Zero(), Eigen::Vector2f::Ones(), 0.0f), SizeError);
}
