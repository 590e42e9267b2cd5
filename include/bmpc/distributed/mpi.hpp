#pragma once
/// \file
/// \brief The MPI communicator (docs/distributed.md): the only code of the library that
/// knows MPI; include it only where MPI is found (CMake target bmpc::mpi, OpenMPI's
/// `libopenmpi-dev` on Debian).
///
/// The sum-allreduce is deterministic and identical on every rank: each rank receives
/// one slice of every rank's values (MPI_Alltoall), adds them in rank order, and the
/// sums are shared (MPI_Allgather). It moves 2 (N − 1) / N of the values per rank, as a
/// ring allreduce does, but never depends on the order MPI's own reductions choose.

#include <mpi.h>

#include <algorithm>
#include <cstddef>
#include <span>
#include <string>
#include <vector>

#include "bmpc/core/error.hpp"
#include "bmpc/distributed/communicator.hpp"

namespace bmpc {

/// \brief MPI_Init_thread / MPI_Finalize for a program's lifetime (thread level
/// "funneled": only the thread that made it calls MPI).
class MpiSession {
 public:
  /// Initialises MPI with the program's arguments (MPI may remove its own from them).
  MpiSession(int& argc, char**& argv) {
    int provided = 0;
    check(MPI_Init_thread(&argc, &argv, MPI_THREAD_FUNNELED, &provided), "MPI_Init_thread");
  }
  /// Finalises MPI.
  ~MpiSession() { MPI_Finalize(); }
  MpiSession(const MpiSession&) = delete;
  MpiSession& operator=(const MpiSession&) = delete;

  /// Throws Error naming `what` and MPI's message unless `code` is MPI_SUCCESS.
  static void check(int code, const char* what) {
    if (code == MPI_SUCCESS) return;
    char text[MPI_MAX_ERROR_STRING];
    int length = 0;
    MPI_Error_string(code, text, &length);
    throw Error(std::string("MPI: ") + what + " failed: " + std::string(text, static_cast<std::size_t>(length)));
  }
};

/// \brief The ranks of an MPI communicator (MPI_COMM_WORLD by default, not owned).
/// Its errors are returned, not fatal, and thrown as Error.
class MpiCommunicator final : public Communicator {
 public:
  /// The ranks of `comm`; throws Error when MPI cannot tell them.
  explicit MpiCommunicator(MPI_Comm comm = MPI_COMM_WORLD) : comm_(comm) {
    MpiSession::check(MPI_Comm_set_errhandler(comm_, MPI_ERRORS_RETURN), "MPI_Comm_set_errhandler");
    MpiSession::check(MPI_Comm_rank(comm_, &rank_), "MPI_Comm_rank");
    MpiSession::check(MPI_Comm_size(comm_, &size_), "MPI_Comm_size");
  }

  int rank() const noexcept override { return rank_; }
  int size() const noexcept override { return size_; }
  void allreduce_sum(std::span<float> values) override { reduce(values, MPI_FLOAT, floats_); }
  void allreduce_sum(std::span<double> values) override { reduce(values, MPI_DOUBLE, doubles_); }
  void broadcast(std::span<std::byte> bytes, int root) override {
    MpiSession::check(MPI_Bcast(bytes.data(), count(bytes.size()), MPI_BYTE, root, comm_), "MPI_Bcast");
  }
  void gather(std::span<const double> mine, std::span<double> all, int root) override {
    MpiSession::check(MPI_Gather(mine.data(), count(mine.size()), MPI_DOUBLE, all.data(), count(mine.size()),
                                 MPI_DOUBLE, root, comm_),
                      "MPI_Gather");
  }
  void barrier() override { MpiSession::check(MPI_Barrier(comm_), "MPI_Barrier"); }

 private:
  static int count(std::size_t n) {
    if (n > static_cast<std::size_t>(1) << 30) throw Error("MpiCommunicator: a message of more than 2^30 values");
    return static_cast<int>(n);
  }

  // Slice r of every rank's values to rank r, summed there in rank order, then shared.
  template <typename S>
  void reduce(std::span<S> values, MPI_Datatype type, std::vector<S>& scratch) {
    if (size_ == 1 || values.empty()) return;
    const std::size_t n = static_cast<std::size_t>(size_);
    const std::size_t slice = (values.size() + n - 1) / n;
    scratch.resize(3 * n * slice);  // no allocation once the largest message was seen
    S* send = scratch.data();                // my values, padded to n slices
    S* received = send + n * slice;          // slice `rank` of every rank, in rank order
    S* summed = received + n * slice;        // every rank's summed slice
    std::copy(values.begin(), values.end(), send);
    std::fill(send + values.size(), send + n * slice, S(0));
    MpiSession::check(MPI_Alltoall(send, count(slice), type, received, count(slice), type, comm_), "MPI_Alltoall");
    S* mine = send;  // reuse: the sum of my slice
    for (std::size_t i = 0; i < slice; ++i) {
      S sum = received[i];
      for (std::size_t r = 1; r < n; ++r) sum += received[r * slice + i];
      mine[i] = sum;
    }
    MpiSession::check(MPI_Allgather(mine, count(slice), type, summed, count(slice), type, comm_), "MPI_Allgather");
    std::copy(summed, summed + values.size(), values.begin());
  }

  MPI_Comm comm_;
  int rank_ = 0, size_ = 1;
  std::vector<float> floats_;
  std::vector<double> doubles_;
};

}  // namespace bmpc
