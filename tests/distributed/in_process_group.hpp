#pragma once
// A communicator group of N ranks inside one process, one thread per rank: the tests'
// stand-in for MPI. Every collective call copies the rank's values into its slot, waits
// for all ranks, and reduces in rank order, as the MPI implementation does.

#include <barrier>
#include <cstring>
#include <vector>

#include "bmpc/distributed/communicator.hpp"

namespace bmpc::test {

class InProcessGroup {
 public:
  explicit InProcessGroup(int n) : barrier_(n), floats_(n), doubles_(n), bytes_(n) {
    members_.reserve(static_cast<std::size_t>(n));
    for (int r = 0; r < n; ++r) members_.emplace_back(*this, r);
  }
  InProcessGroup(const InProcessGroup&) = delete;
  InProcessGroup& operator=(const InProcessGroup&) = delete;

  // The communicator of rank `r`.
  bmpc::Communicator& rank(int r) { return members_[static_cast<std::size_t>(r)]; }

 private:
  class Member final : public bmpc::Communicator {
   public:
    Member(InProcessGroup& group, int rank) : group_(group), rank_(rank) {}
    int rank() const noexcept override { return rank_; }
    int size() const noexcept override { return static_cast<int>(group_.members_.size()); }
    void allreduce_sum(std::span<float> v) override { reduce(group_.floats_, v); }
    void allreduce_sum(std::span<double> v) override { reduce(group_.doubles_, v); }
    void broadcast(std::span<std::byte> bytes, int root) override {
      if (rank_ == root) group_.bytes_[0].assign(bytes.begin(), bytes.end());
      group_.barrier_.arrive_and_wait();
      if (rank_ != root) std::memcpy(bytes.data(), group_.bytes_[0].data(), bytes.size());
      group_.barrier_.arrive_and_wait();
    }
    void gather(std::span<const double> mine, std::span<double> all, int root) override {
      group_.doubles_[static_cast<std::size_t>(rank_)].assign(mine.begin(), mine.end());
      group_.barrier_.arrive_and_wait();
      if (rank_ == root) {
        for (int r = 0; r < size(); ++r) {
          const auto& slot = group_.doubles_[static_cast<std::size_t>(r)];
          std::copy(slot.begin(), slot.end(), all.begin() + static_cast<std::ptrdiff_t>(r * mine.size()));
        }
      }
      group_.barrier_.arrive_and_wait();
    }
    void barrier() override { group_.barrier_.arrive_and_wait(); }

   private:
    template <typename S>
    void reduce(std::vector<std::vector<S>>& slots, std::span<S> v) {
      slots[static_cast<std::size_t>(rank_)].assign(v.begin(), v.end());
      group_.barrier_.arrive_and_wait();
      for (std::size_t i = 0; i < v.size(); ++i) {
        S sum = slots[0][i];
        for (std::size_t r = 1; r < slots.size(); ++r) sum += slots[r][i];
        v[i] = sum;
      }
      group_.barrier_.arrive_and_wait();  // nobody overwrites a slot still being read
    }
    InProcessGroup& group_;
    int rank_;
  };

  std::barrier<> barrier_;
  std::vector<std::vector<float>> floats_;
  std::vector<std::vector<double>> doubles_;
  std::vector<std::vector<std::byte>> bytes_;
  std::vector<Member> members_;
};

}  // namespace bmpc::test
