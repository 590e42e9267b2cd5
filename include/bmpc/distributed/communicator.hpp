#pragma once
/// \file
/// \brief The communicator a learner averages its gradients through (docs/distributed.md):
/// rank and size, a sum-allreduce of float and double spans, broadcast, gather of a few
/// scalars, barrier. `SingleProcess` is the default and does nothing;
/// `bmpc/distributed/mpi.hpp` is the MPI implementation, the only code that knows MPI.
///
/// Every implementation reduces in rank order (rank 0's values first), so that the
/// result is bit-identical on every rank and from run to run for a fixed size.

#include <algorithm>
#include <cstddef>
#include <span>
#include <vector>

namespace bmpc {

/// \brief A group of processes that train one agent together. All calls are collective:
/// every rank makes the same calls in the same order with spans of the same sizes.
class Communicator {
 public:
  virtual ~Communicator() = default;
  /// This process's index, 0 ≤ rank < size.
  virtual int rank() const noexcept = 0;
  /// The number of processes.
  virtual int size() const noexcept = 0;
  /// Replaces `values` on every rank by the sum over the ranks, added in rank order.
  virtual void allreduce_sum(std::span<float> values) = 0;
  /// Replaces `values` on every rank by the sum over the ranks, added in rank order.
  virtual void allreduce_sum(std::span<double> values) = 0;
  /// Copies `bytes` of rank `root` to every other rank.
  virtual void broadcast(std::span<std::byte> bytes, int root) = 0;
  /// On `root`, `all` (size() · mine.size() values) receives every rank's `mine` in rank
  /// order; `all` is ignored elsewhere.
  virtual void gather(std::span<const double> mine, std::span<double> all, int root) = 0;
  /// Returns once every rank has called it.
  virtual void barrier() = 0;

  /// One sum over the ranks, in one message packed in `packed`: every span of `means`
  /// becomes its mean over the ranks, and every span of `gathers` (size() equal slots,
  /// this rank's values in slot(), zeros elsewhere) every rank's values in rank order.
  /// Nothing to do for one process, so that a single-process result is unchanged to the bit.
  template <typename S>
  void reduce(std::span<const std::span<S>> means, std::span<const std::span<S>> gathers, std::vector<S>& packed) {
    if (size() == 1) return;
    std::size_t total = 0;
    for (const auto& part : means) total += part.size();
    for (const auto& part : gathers) total += part.size();
    packed.resize(total);
    auto at = packed.begin();
    for (const auto& part : means) at = std::copy(part.begin(), part.end(), at);
    for (const auto& part : gathers) at = std::copy(part.begin(), part.end(), at);
    allreduce_sum(std::span<S>(packed));
    const S ranks = static_cast<S>(size());
    auto from = packed.cbegin();
    for (const auto& part : means) {
      for (S& v : part) v = *from++ / ranks;
    }
    for (const auto& part : gathers) {
      std::copy(from, from + static_cast<std::ptrdiff_t>(part.size()), part.begin());
      from += static_cast<std::ptrdiff_t>(part.size());
    }
  }

  /// Sizes `all` for a gather of `count` values per rank (zeros) and returns this rank's
  /// slot of it, which reduce() then fills with every rank's.
  template <typename S>
  std::span<S> slot(std::vector<S>& all, std::size_t count) {
    all.assign(count * static_cast<std::size_t>(size()), S(0));
    return std::span<S>(all).subspan(count * static_cast<std::size_t>(rank()), count);
  }

  /// Replaces `values` by their mean over the ranks (the sum in rank order, divided by
  /// size); nothing to do for one process.
  template <typename S>
  void allreduce_mean(std::span<S> values) {
    if (size() == 1) return;
    allreduce_sum(values);
    const S n = static_cast<S>(size());
    for (S& v : values) v /= n;
  }
};

/// \brief One process: every reduction is the identity.
class SingleProcess final : public Communicator {
 public:
  int rank() const noexcept override { return 0; }
  int size() const noexcept override { return 1; }
  void allreduce_sum(std::span<float>) override {}
  void allreduce_sum(std::span<double>) override {}
  void broadcast(std::span<std::byte>, int) override {}
  void gather(std::span<const double> mine, std::span<double> all, int) override {
    for (std::size_t i = 0; i < mine.size() && i < all.size(); ++i) all[i] = mine[i];
  }
  void barrier() override {}
};

/// The process-wide single-process communicator, every learner's default.
inline Communicator& single_process() noexcept {
  static SingleProcess instance;
  return instance;
}

}  // namespace bmpc
