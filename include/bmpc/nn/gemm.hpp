#pragma once
/// \file
/// \brief Matrix products without heap allocation. Eigen's GEMM allocates its packing
/// buffers on every call (with std::malloc, so no `operator new` counter sees it); a
/// `Gemm` allocates them once for the largest product it will serve and reuses them.

#include <Eigen/Core>
#include <memory>

#include "bmpc/detail/macros.hpp"
#include "bmpc/nn/tensor.hpp"

namespace bmpc::nn {

/// \brief A reusable product engine for y += W x with W column-major.
///
/// Default-constructed, it falls back to Eigen's product (which allocates). Sized with
/// reserve(), products up to max_rows × max_cols with inner size up to max_depth use
/// the preallocated packing buffers and allocate nothing. Not thread-safe: one per thread.
/// \tparam S scalar type
template <typename S>
class Gemm {
  // Eigen 3.4's blocking space: the packing buffers and the cache block sizes.
  using Blocking = Eigen::internal::gemm_blocking_space<Eigen::ColMajor, S, S, Eigen::Dynamic,
                                                        Eigen::Dynamic, Eigen::Dynamic>;
  using Kernel = Eigen::internal::general_matrix_matrix_product<Index, S, Eigen::ColMajor, false, S,
                                                                Eigen::ColMajor, false,
                                                                Eigen::ColMajor, 1>;

 public:
  Gemm() = default;
  /// Constructs and calls reserve(max_rows, max_cols, max_depth).
  Gemm(Index max_rows, Index max_cols, Index max_depth) { reserve(max_rows, max_cols, max_depth); }

  /// Allocates packing buffers for products up to max_rows × max_cols, inner size ≤ max_depth.
  void reserve(Index max_rows, Index max_cols, Index max_depth) {
    blocking_ = std::make_unique<Blocking>(max_rows, max_cols, max_depth, 1, true);
    blocking_->allocateAll();
    max_rows_ = max_rows;
    max_cols_ = max_cols;
    max_depth_ = max_depth;
  }
  /// Whether reserve() was called; if not, every product falls back to Eigen's.
  bool reserved() const noexcept { return blocking_ != nullptr; }

  /// y += W x. W: m × k (any column-major dense object with unit inner stride),
  /// x: k × n, y: m × n.
  template <typename W, typename X, typename Y>
  void multiply_add(const W& w, const X& x, Y& y) noexcept {
    const Index m = w.rows(), k = w.cols(), n = x.cols();
    BMPC_ASSERT(x.rows() == k && y.rows() == m && y.cols() == n, "Gemm: shapes do not match");
    // The kernel reads every operand as column-major; Eigen stores 1-row matrices
    // row-major, and those products are matrix-vector ones anyway.
    constexpr bool column_major = !W::IsRowMajor && !X::IsRowMajor && !Y::IsRowMajor;
    if (n == 1) {
      y.col(0).noalias() += w * x.col(0);  // matrix-vector: Eigen allocates nothing here
    } else if (column_major && blocking_ != nullptr && m <= max_rows_ && n <= max_cols_ &&
               k <= max_depth_) {
      Kernel::run(m, n, k, w.data(), w.outerStride(), x.data(), x.outerStride(), y.data(), 1,
                  y.outerStride(), S(1), *blocking_, nullptr);
    } else {
      y.noalias() += w * x;
    }
  }

 private:
  std::unique_ptr<Blocking> blocking_;
  Index max_rows_ = 0, max_cols_ = 0, max_depth_ = 0;
};

}  // namespace bmpc::nn
