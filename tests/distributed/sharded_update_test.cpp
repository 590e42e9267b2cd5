// Data-parallel training (docs/distributed.md, docs/design.md): two learners, each given
// half of a batch and averaging through a communicator, take the update of one learner on
// the whole batch; so does one learner whose update runs its batch's shards on a pool of
// threads.

#include <catch2/catch.hpp>

#include <mutex>
#include <thread>
#include <utility>
#include <vector>

#include "bmpc/agent/config.hpp"
#include "bmpc/learn.hpp"
#include "bmpc/model.hpp"
#include "distributed/batch_slices.hpp"
#include "distributed/in_process_group.hpp"
#include "support/finite_difference.hpp"

using namespace bmpc;
using nn::Index;

// The file's own namespace: the folder's tests compile as one unity file.
namespace sharded_update {

constexpr Dims kTiny{.obs = 5, .action = 2, .latent = 16, .mlp = 12, .enc = 10};
using Tiny = Learner<kTiny, double>;

TEST_CASE("two ranks with half a batch each take the whole batch's update", "[distributed]") {
  // Dropout off: its masks come from each rank's own stream, a different (equally valid) draw.
  LearnerConfig config;
  config.value_dropout = 0.0;
  ModelConfig model_config;
  model_config.discount = 0.99;
  const int h = 3;
  const Index size = 8;
  Rng rng(11);
  const auto [batch, td, pi] = test::random_update<kTiny>(h, size, rng);

  Tiny whole(model_config, config, 5), rank0(model_config, config, 5), rank1(model_config, config, 5);
  // Each rank on one thread, or sharding its half over two threads of its own.
  const int threads = GENERATE(1, 2);
  INFO(threads << " threads per rank");
  ThreadPool pool0(threads), pool1(threads);
  rank0.set_thread_pool(pool0);
  rank1.set_thread_pool(pool1);
  test::InProcessGroup group(2);
  rank0.set_communicator(group.rank(0));
  rank1.set_communicator(group.rank(1));
  const auto b0 = test::sequences(batch, 0, size / 2), b1 = test::sequences(batch, size / 2, size / 2);
  const auto td0 = test::columns(td, h, size, 0, size / 2), td1 = test::columns(td, h, size, size / 2, size / 2);
  const auto pi0 = test::columns(pi, h, size, 0, size / 2), pi1 = test::columns(pi, h, size, size / 2, size / 2);

  for (int step = 0; step < 3; ++step) {
    INFO("update " << step);
    const auto expected = whole.update(batch, UpdatePhase::training, {.td = &td, .policy = &pi});
    UpdateInfo<double> second{};
    std::thread other([&] { second = rank1.update(b1, UpdatePhase::training, {.td = &td1, .policy = &pi1}); });
    const auto first = rank0.update(b0, UpdatePhase::training, {.td = &td0, .policy = &pi0});
    other.join();

    // The ranks agree to the bit: the same averaged gradients, reduced in rank order.
    CHECK(rank0.model().model_params() == rank1.model().model_params());
    CHECK(rank0.model().policy_params() == rank1.model().policy_params());
    CHECK(rank0.target_value_params() == rank1.target_value_params());
    CHECK(rank0.scale().value() == rank1.scale().value());
    CHECK(first.model.total == second.model.total);
    // And the whole batch's update, up to the order of the sums (a half's sum, then the
    // mean of two, against one sum of eight columns): a few ulps of every gradient, far
    // below 1e-12 in the parameters after Adam's normalised steps of lr = 3e-4.
    CHECK((rank0.model().model_params() - whole.model().model_params()).cwiseAbs().maxCoeff() < 1e-12);
    CHECK((rank0.model().policy_params() - whole.model().policy_params()).cwiseAbs().maxCoeff() < 1e-12);
    CHECK((rank0.target_value_params() - whole.target_value_params()).cwiseAbs().maxCoeff() < 1e-12);
    CHECK(rank0.scale().value() == Approx(whole.scale().value()).epsilon(1e-12));
    CHECK(first.model.total == Approx(expected.model.total).epsilon(1e-12));
    CHECK(first.model.consistency == Approx(expected.model.consistency).epsilon(1e-12));
    CHECK(first.policy_loss == Approx(expected.policy_loss).epsilon(1e-12));
    CHECK(first.kl == Approx(expected.kl).epsilon(1e-12));
    CHECK(first.model_grad_norm == Approx(expected.model_grad_norm).epsilon(1e-12));
    CHECK(first.policy_updated);
  }
  // The updates changed the weights: the comparison is not of untouched parameters.
  CHECK(whole.rest_adam().step == 3);
}

// The update of one batch by a learner on one thread and by the same learner on a pool of
// `threads`, with every random draw fixed: the two agree up to the order of the sums.
template <Dims D>
void check_threads_take_one_thread_update(const ModelConfig& model_config, const LearnerConfig& config, Index size,
                                          int threads, UpdatePhase phase = UpdatePhase::training) {
  const bool episodic = model_config.episodic;
  using L = Learner<D, double>;
  const int h = 3;
  Rng rng(17);
  auto [batch, td, pi] = test::random_update<D>(h, size, rng);
  if (episodic) {
    for (Index i = 0; i < batch.terminated.size(); ++i) batch.terminated.data()[i] = rng.uniform() < 0.3 ? 1.0 : 0.0;
  }
  // A max-Q policy steps on all H + 1 latents: one more step of noise.
  nn::Batch<double, D.action> pi_q(D.action, (h + 1) * size), pi_b(D.action, h * size);
  test::fill_normal(pi_q, rng);
  test::fill_normal(pi_b, rng);
  const bool a_max_q = config.objective == PolicyObjective::max_q;
  const bool b_max_q = config.b_objective == PolicyObjective::max_q;
  const MemberPair pair_td{0, 1}, pair_pi{1, 0};
  typename L::Noise noise{.td = &td, .policy = a_max_q ? &pi_q : &pi, .policy_b = b_max_q ? &pi_q : &pi_b};
  if constexpr (L::q_value) {
    noise.pair_td = &pair_td;
    noise.pair_pi = &pair_pi;
  }

  L one(model_config, config, 5), many(model_config, config, 5);
  ThreadPool pool(threads);
  many.set_thread_pool(pool);
  for (int step = 0; step < 3; ++step) {
    INFO("update " << step << ", " << threads << " threads, " << size << " sequences");
    const auto expected = one.update(batch, phase, noise);
    const auto got = many.update(batch, phase, noise);
    CHECK((many.model().model_params() - one.model().model_params()).cwiseAbs().maxCoeff() < 1e-12);
    for (int k = 0; k < D.num_policies; ++k) {
      CHECK((many.model().policy_params(k) - one.model().policy_params(k)).cwiseAbs().maxCoeff() < 1e-12);
      CHECK(many.scale(k).value() == Approx(one.scale(k).value()).epsilon(1e-12));
    }
    if (episodic) {
      CHECK((many.model().termination_params() - one.model().termination_params()).cwiseAbs().maxCoeff() < 1e-12);
      CHECK(got.model.termination == Approx(expected.model.termination).epsilon(1e-12));
    }
    CHECK((many.target_value_params() - one.target_value_params()).cwiseAbs().maxCoeff() < 1e-12);
    CHECK(got.model.total == Approx(expected.model.total).epsilon(1e-12));
    CHECK(got.model.consistency == Approx(expected.model.consistency).epsilon(1e-12));
    CHECK(got.model.value == Approx(expected.model.value).epsilon(1e-12));
    CHECK(got.model_grad_norm == Approx(expected.model_grad_norm).epsilon(1e-12));
    CHECK(got.policy_loss == Approx(expected.policy_loss).epsilon(1e-12));
    CHECK(got.policy_grad_norm == Approx(expected.policy_grad_norm).epsilon(1e-12));
    CHECK(got.policy_std == Approx(expected.policy_std).epsilon(1e-12));
    CHECK(got.policy_entropy == Approx(expected.policy_entropy).epsilon(1e-12));
    CHECK(got.kl == Approx(expected.kl).epsilon(1e-12));
    CHECK(got.policy_b_loss == Approx(expected.policy_b_loss).epsilon(1e-12));
    CHECK(got.policy_updated == expected.policy_updated);
  }
  // The updates changed the weights: the comparison is not of untouched parameters.
  CHECK(one.rest_adam().step == 3);
  const bool policy_steps = phase == UpdatePhase::training || config.objective == PolicyObjective::max_q;
  CHECK(one.policy_adam(0).step == (policy_steps ? 3 : 0));
}

TEST_CASE("an update on several threads takes the one-thread update", "[distributed][threads]") {
  LearnerConfig config;
  config.value_dropout = 0.0;  // the masks of several shards come from their own streams
  ModelConfig model_config;
  model_config.discount = 0.99;
  SECTION("BMPC, two threads, equal shards") { check_threads_take_one_thread_update<kTiny>(model_config, config, 8, 2); }
  SECTION("BMPC, two threads, shards of 3 and 4 sequences") {
    check_threads_take_one_thread_update<kTiny>(model_config, config, 7, 2);
  }
  SECTION("BMPC, three threads, a value target of three imagined steps") {
    config.td_horizon = 3;
    check_threads_take_one_thread_update<kTiny>(model_config, config, 8, 3);
  }
  SECTION("more threads than sequences: one shard per sequence") {
    check_threads_take_one_thread_update<kTiny>(model_config, config, 2, 3);
  }
  SECTION("BMPC, episodic") {
    model_config.episodic = true;
    check_threads_take_one_thread_update<kTiny>(model_config, config, 7, 2);
  }
  SECTION("BMPC, pretraining: the model step alone") {
    check_threads_take_one_thread_update<kTiny>(model_config, config, 8, 2, UpdatePhase::pretraining);
  }
}

constexpr Dims kTinyQ = recipe_dims(kTiny, Recipe::variant1);

TEST_CASE("the recipes' updates on several threads take the one-thread update", "[distributed][threads]") {
  for (Recipe recipe : {Recipe::tdmpc2, Recipe::variant1}) {
    AgentConfig agent = apply_recipe(AgentConfig{}, recipe);
    agent.learner.value_dropout = 0.0;
    agent.model.discount = 0.99;
    INFO(names(recipe)[static_cast<int>(recipe)]);
    if (recipe == Recipe::variant1) {
      check_threads_take_one_thread_update<kTinyQ>(agent.model, agent.learner, 7, 2);
    } else {  // TD-MPC2, episodic, in pretraining (its max-Q policy steps there) and training
      constexpr Dims kOne = recipe_dims(kTiny, Recipe::tdmpc2);
      agent.model.episodic = true;
      check_threads_take_one_thread_update<kOne>(agent.model, agent.learner, 6, 2, UpdatePhase::pretraining);
      check_threads_take_one_thread_update<kOne>(agent.model, agent.learner, 6, 2);
    }
  }
}

TEST_CASE("an update on several threads is the same from run to run", "[distributed][threads]") {
  // Dropout on and nothing fixed: every draw comes from the learner's seed.
  LearnerConfig config;
  config.value_dropout = 0.1;
  const int h = 3;
  const Index size = 9;
  Rng rng(23);
  const auto [batch, td, pi] = test::random_update<kTiny>(h, size, rng);
  ModelConfig model_config;
  model_config.discount = 0.99;
  Tiny first(model_config, config, 5), second(model_config, config, 5), one(model_config, config, 5);
  ThreadPool pool_a(2), pool_b(2);
  first.set_thread_pool(pool_a);
  second.set_thread_pool(pool_b);
  for (int step = 0; step < 3; ++step) {
    const auto a = first.update(batch);
    const auto b = second.update(batch);
    one.update(batch);
    CHECK(a.model.total == b.model.total);
    CHECK(a.policy_loss == b.policy_loss);
  }
  CHECK(first.model().model_params() == second.model().model_params());
  CHECK(first.model().policy_params() == second.model().policy_params());
  CHECK(first.target_value_params() == second.target_value_params());
  CHECK(first.rng()() == second.rng()());
  // Dropout masks of their own: not the one-thread update's draw, but close to it.
  CHECK(first.model().model_params() != one.model().model_params());
  CHECK((first.model().model_params() - one.model().model_params()).cwiseAbs().maxCoeff() < 1e-2);
}

TEST_CASE("the threads' parts of a pass over parameters cover it once, from whole cache lines",
          "[distributed][threads]") {
  for (const int threads : {1, 2, 3}) {
    ThreadPool pool(threads);
    learn::Shards<learn::ShardBase<float>> shards;
    shards.set_pool(&pool);
    for (const Index size : {0, 1, 15, 16, 17, 100, 1000}) {
      INFO(threads << " threads, " << size << " parameters");
      std::vector<int> seen(static_cast<std::size_t>(size), 0);
      std::vector<std::pair<Index, Index>> parts;
      std::mutex mutex;
      shards.split(size, [&](Index first, Index count) {
        for (Index i = first; i < first + count; ++i) ++seen[static_cast<std::size_t>(i)];
        const std::lock_guard lock(mutex);
        parts.emplace_back(first, count);
      });
      for (const int n : seen) CHECK(n == 1);
      CHECK(static_cast<int>(parts.size()) <= threads);
      for (const auto& [first, count] : parts) {
        CHECK(first % 16 == 0);
        CHECK(count > 0);
      }
    }
  }
}

}  // namespace sharded_update
