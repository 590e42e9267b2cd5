// Data-parallel training (docs/distributed.md): two learners, each given half of a batch
// and averaging through a communicator, take the update of one learner on the whole batch.

#include <catch2/catch.hpp>

#include <thread>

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

}  // namespace sharded_update
