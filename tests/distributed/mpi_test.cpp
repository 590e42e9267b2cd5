// Run under mpirun with any number of ranks: the MPI communicator's reductions are the
// sums in rank order and identical on every rank, broadcast and gather move the right
// values, and learners sharing a batch across the ranks take the whole batch's update
// with bit-identical weights everywhere. Rank 0 prints PASS; a failure aborts all ranks.

#include <cstdio>
#include <cstring>
#include <exception>
#include <string_view>
#include <vector>

#include "bmpc/distributed/mpi.hpp"
#include "bmpc/io/checkpoint.hpp"
#include "bmpc/learn.hpp"
#include "bmpc/model.hpp"
#include "distributed/batch_slices.hpp"
#include "support/finite_difference.hpp"

using namespace bmpc;
using nn::Index;

namespace {

void require(bool ok, const char* what, int rank) {
  if (ok) return;
  std::fprintf(stderr, "rank %d: FAILED: %s\n", rank, what);
  MPI_Abort(MPI_COMM_WORLD, 1);
}

// Every rank holds the same bytes: their 64-bit FNV-1a hashes, gathered on rank 0, agree.
template <typename T>
bool same_everywhere(Communicator& comm, const T* data, std::size_t n) {
  const std::uint64_t h = io::fnv1a(std::string_view(reinterpret_cast<const char*>(data), n * sizeof(T)));
  // Two exact halves of the hash as doubles.
  const double mine[2] = {static_cast<double>(h >> 32), static_cast<double>(h & 0xffffffffull)};
  std::vector<double> all(2 * static_cast<std::size_t>(comm.size()));
  comm.gather(mine, all, 0);
  double verdict = 1;
  if (comm.rank() == 0) {
    for (int r = 1; r < comm.size(); ++r) {
      if (all[2 * r] != all[0] || all[2 * r + 1] != all[1]) verdict = 0;
    }
  }
  comm.broadcast(std::as_writable_bytes(std::span<double>(&verdict, 1)), 0);
  return verdict == 1;
}

template <typename S>
void check_sums(Communicator& comm) {
  const int n = 37;  // not a multiple of the slices: the padding is exercised
  // Every rank's values, drawn from the rank's seed: stored numbers, so that the
  // expected sums see exactly the values the ranks send.
  std::vector<std::vector<S>> values(static_cast<std::size_t>(comm.size()));
  for (int r = 0; r < comm.size(); ++r) {
    Rng rng(1000 + static_cast<std::uint64_t>(r));
    for (int i = 0; i < n; ++i) values[static_cast<std::size_t>(r)].push_back(static_cast<S>(rng.normal()));
  }
  std::vector<S> v = values[static_cast<std::size_t>(comm.rank())];
  comm.allreduce_sum(std::span<S>(v));
  for (int i = 0; i < n; ++i) {
    S expected = values[0][static_cast<std::size_t>(i)];
    for (int r = 1; r < comm.size(); ++r) expected += values[static_cast<std::size_t>(r)][static_cast<std::size_t>(i)];
    require(v[static_cast<std::size_t>(i)] == expected, "allreduce_sum is the sum in rank order", comm.rank());
  }
  require(same_everywhere(comm, v.data(), v.size()), "allreduce_sum is identical on every rank", comm.rank());
}

constexpr Dims kTiny{.obs = 5, .action = 2, .latent = 16, .mlp = 12, .enc = 10};

void check_learners(Communicator& comm) {
  LearnerConfig config;
  config.value_dropout = 0.0;  // masks come from each rank's own stream
  ModelConfig model_config;
  model_config.discount = 0.99;
  const int h = 3;
  const Index share = 3, size = share * comm.size();
  Rng rng(11);  // the same whole batch and noise on every rank
  const auto [batch, td, pi] = test::random_update<kTiny>(h, size, rng);
  const Index first = share * comm.rank();
  const auto mine = test::sequences(batch, first, share);
  const auto td_mine = test::columns(td, h, size, first, share), pi_mine = test::columns(pi, h, size, first, share);

  Learner<kTiny, double> whole(model_config, config, 5), rank(model_config, config, 5);
  rank.set_communicator(comm);
  for (int step = 0; step < 3; ++step) {
    whole.update(batch, UpdatePhase::training, {.td = &td, .policy = &pi});
    rank.update(mine, UpdatePhase::training, {.td = &td_mine, .policy = &pi_mine});
    const auto& p = rank.model().model_params();
    require(same_everywhere(comm, p.data(), static_cast<std::size_t>(p.size())), "model weights identical on every rank",
            comm.rank());
    require(same_everywhere(comm, rank.model().policy_params().data(),
                            static_cast<std::size_t>(rank.model().policy_params().size())),
            "policy weights identical on every rank", comm.rank());
    require((p - whole.model().model_params()).cwiseAbs().maxCoeff() < 1e-12, "the whole batch's model step", comm.rank());
    require((rank.model().policy_params() - whole.model().policy_params()).cwiseAbs().maxCoeff() < 1e-12,
            "the whole batch's policy step", comm.rank());
    require(std::abs(rank.scale().value() - whole.scale().value()) < 1e-12, "the whole batch's running scale", comm.rank());
  }
}

}  // namespace

int main(int argc, char** argv) {
  MpiSession session(argc, argv);
  try {
    MpiCommunicator comm;
    check_sums<float>(comm);
    check_sums<double>(comm);
    // Broadcast from the last rank, gather on rank 0.
    double root_value = comm.rank() == comm.size() - 1 ? 42.5 : -1.0;
    comm.broadcast(std::as_writable_bytes(std::span<double>(&root_value, 1)), comm.size() - 1);
    require(root_value == 42.5, "broadcast", comm.rank());
    const double mine[2] = {static_cast<double>(comm.rank()), 10.0 * comm.rank()};
    std::vector<double> all(2 * static_cast<std::size_t>(comm.size()));
    comm.gather(mine, all, 0);
    if (comm.rank() == 0) {
      for (int r = 0; r < comm.size(); ++r) require(all[2 * r] == r && all[2 * r + 1] == 10.0 * r, "gather", 0);
    }
    check_learners(comm);
    comm.barrier();
    if (comm.rank() == 0) std::printf("%d ranks: PASS\n", comm.size());
  } catch (const std::exception& e) {
    std::fprintf(stderr, "rank error: %s\n", e.what());
    MPI_Abort(MPI_COMM_WORLD, 1);
  }
  return 0;
}
