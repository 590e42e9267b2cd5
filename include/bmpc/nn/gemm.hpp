#pragma once
/// \file
/// \brief The one place that decides how a layer's products are computed.
///
/// Two kernels: Eigen's GEMM (the portable path) and, where the build defines
/// BMPC_WITH_LIBXSMM (CMake option BMPC_KERNELS, docs/performance.md "Kernels"),
/// libxsmm's JIT-generated small-matrix kernels. Eigen's GEMM allocates its packing
/// buffers on every call (with std::malloc, so no `operator new` counter sees it); a
/// `Gemm` allocates them once for the largest product it will serve and reuses them.
/// libxsmm kernels do not block for the cache, so a `Gemm` does: prepare() cuts W into
/// tiles of rows (and, for very deep layers, of columns) that fit half the core's L2
/// cache and generates a kernel per tile shape, each working on panels of kPanel
/// columns of x in place (leading dimensions m, k and m). A product runs tile by tile,
/// each tile over every panel, so a tile is read from memory once per product. The
/// tiles of W's first columns write y (β = 0: y is not read first, nor zeroed), the
/// tiles after them add to it. The columns left over after whole panels go through
/// Eigen's kernel.

#include <Eigen/Core>
#include <algorithm>
#include <array>
#include <memory>
#include <type_traits>

#if defined(BMPC_WITH_LIBXSMM)
#include <libxsmm.h>
#endif

#include "bmpc/core/macros.hpp"
#include "bmpc/nn/tensor.hpp"

namespace bmpc::nn {

/// \brief A reusable product engine for y = W x with W column-major (and y += W xᵀ).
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

  /// Columns per accelerated kernel call (the panel width the kernels are made for).
  static constexpr Index kPanel = 64;
  /// Bytes of W one tile may hold: half the core's L2 cache (as Eigen reads it), so
  /// that a panel of x and of y fit beside it while the kernel runs over the panels.
  static Index default_tile_bytes() noexcept {
    static const Index bytes = std::max<Index>(Eigen::l2CacheSize() / 2, 64 * 1024);
    return bytes;
  }
  /// Whether this build computes products with libxsmm's kernels.
  static constexpr bool accelerated() noexcept {
#if defined(BMPC_WITH_LIBXSMM)
    return std::is_same_v<S, float> || std::is_same_v<S, double>;
#else
    return false;
#endif
  }

  /// Plans the accelerated product of an m × k matrix and keeps it in this object: W is
  /// cut into tiles of at most `tile_bytes` (default_tile_bytes()) and a kernel is
  /// generated for each tile shape. A no-op on the Eigen path, for a shape already kept
  /// and once kMaxShapes shapes are kept; a shape that cannot be planned (more than
  /// kMaxTiles tiles, or no kernel) is kept as Eigen's, so that it is not tried again.
  /// Call it at construction for every layer shape: multiply() only looks the plan up
  /// here, so it neither allocates nor takes libxsmm's registry lock.
  /// A shape already kept keeps its first plan.
  void prepare(Index m, Index k, Index tile_bytes = default_tile_bytes()) noexcept {
    prepare_shape(m, k, 0, tile_bytes);
  }
  /// Plans multiply_add_transposed() of an m × k W and an n × k x, as prepare() does.
  void prepare_transposed(Index m, Index k, Index n, Index tile_bytes = default_tile_bytes()) noexcept {
    if (n > 0) prepare_shape(m, k, n, tile_bytes);
  }
  /// Shapes one Gemm keeps plans for (a network's layers, and in training their
  /// backward's shapes too).
  static constexpr int kMaxShapes = 16;
  /// Tiles one shape may be cut into.
  static constexpr int kMaxTiles = 16;
  /// How many kernel tiles the product of a prepared m × k matrix runs on (0: it goes
  /// through Eigen's kernel).
  int tiles(Index m, Index k) const noexcept {
    const Shape* shape = find(m, k, 0);
    return shape != nullptr ? shape->count : 0;
  }
  /// The same for a product of W (m × k) and the transpose of an n × k x.
  int tiles_transposed(Index m, Index k, Index n) const noexcept {
    const Shape* shape = n > 0 ? find(m, k, n) : nullptr;
    return shape != nullptr ? shape->count : 0;
  }

  /// y = W x, y's values before not read. W: m × k (any column-major dense object with
  /// unit inner stride), x: k × n, y: m × n.
  template <typename W, typename X, typename Y>
  void multiply(const W& w, const X& x, Y& y) noexcept {
    const Index m = w.rows(), k = w.cols(), n = x.cols();
    BMPC_ASSERT(x.rows() == k && y.rows() == m && y.cols() == n, "Gemm: shapes do not match");
    // The kernel reads every operand as column-major; Eigen stores 1-row matrices
    // row-major, and those products are matrix-vector ones anyway.
    constexpr bool column_major = !W::IsRowMajor && !X::IsRowMajor && !Y::IsRowMajor;
    if (n == 1) {
      y.col(0).noalias() = w * x.col(0);  // matrix-vector: Eigen allocates nothing here
      return;
    }
    Index done = 0;
    if constexpr (accelerated() && column_major) {
      // Contiguous operands only (the layers' batches and weights are): the kernel is
      // made for leading dimensions m, k and m.
      if (n >= kPanel && w.outerStride() == m && x.outerStride() == k && y.outerStride() == m) {
        if (const Shape* shape = find(m, k, 0); shape != nullptr && shape->count > 0) {
          done = n / kPanel * kPanel;
          for (int t = 0; t < shape->count; ++t) {
            const Tile& tile = shape->tiles[t];
            const S* w_tile = w.data() + tile.col * m + tile.row;
            for (Index j = 0; j < done; j += kPanel) {
              tile.f(w_tile, x.data() + j * k + tile.col, y.data() + j * m + tile.row);
            }
          }
        }
      }
    }
    if (done == n) return;
    if (done > 0) {  // the columns left over
      auto x_rest = x.rightCols(n - done);
      auto y_rest = y.rightCols(n - done);
      eigen_multiply(w, x_rest, y_rest);
    } else {
      eigen_multiply(w, x, y);
    }
  }

  /// y += W xᵀ without copying xᵀ. W: m × k, x: n × k, y: m × n, all contiguous and
  /// column-major: a layer's weight gradient d xᵀ. On the accelerated path the kernel
  /// reads x transposed (prepare_transposed); otherwise, and for the columns of y left
  /// over after whole panels, Eigen's product.
  template <typename W, typename X, typename Y>
  void multiply_add_transposed(const W& w, const X& x, Y& y) noexcept {
    const Index m = w.rows(), k = w.cols(), n = x.rows();
    BMPC_ASSERT(x.cols() == k && y.rows() == m && y.cols() == n, "Gemm: shapes do not match");
    constexpr bool column_major = !W::IsRowMajor && !X::IsRowMajor && !Y::IsRowMajor;
    Index done = 0;
    if constexpr (accelerated() && column_major) {
      if (n >= kPanel && w.outerStride() == m && x.outerStride() == n && y.outerStride() == m) {
        if (const Shape* shape = find(m, k, n); shape != nullptr && shape->count > 0) {
          done = n / kPanel * kPanel;
          for (int t = 0; t < shape->count; ++t) {
            const Tile& tile = shape->tiles[t];
            const S* w_tile = w.data() + tile.col * m + tile.row;
            for (Index j = 0; j < done; j += kPanel) {
              tile.f(w_tile, x.data() + tile.col * n + j, y.data() + j * m + tile.row);
            }
          }
        }
      }
    }
    if (done == n) return;
    y.rightCols(n - done).noalias() += w * x.bottomRows(n - done).transpose();
  }

 private:
  template <typename W, typename X, typename Y>
  void eigen_multiply(const W& w, const X& x, Y& y) noexcept {
    const Index m = w.rows(), k = w.cols(), n = x.cols();
    constexpr bool column_major = !W::IsRowMajor && !X::IsRowMajor && !Y::IsRowMajor;
    if (column_major && n > 1 && blocking_ != nullptr && m <= max_rows_ && n <= max_cols_ &&
        k <= max_depth_) {
      y.setZero();  // Eigen's kernel adds to y
      Kernel::run(m, n, k, w.data(), w.outerStride(), x.data(), x.outerStride(), y.data(), 1,
                  y.outerStride(), S(1), *blocking_, nullptr);
    } else {
      y.noalias() = w * x;
    }
  }

#if defined(BMPC_WITH_LIBXSMM)
  using KernelFn = std::conditional_t<std::is_same_v<S, float>, libxsmm_smmfunction, libxsmm_dmmfunction>;
  // y(rows × kPanel) = β y + W(rows × depth) x(depth × kPanel), column-major, leading
  // dimensions m, k and m: the tile works on the operands in place. With n_t > 0, x is
  // read transposed from an n_t × k matrix (leading dimension n_t).
  static KernelFn generate(Index rows, Index depth, Index m, Index k, Index n_t, bool add) noexcept {
    if constexpr (!accelerated()) {
      return nullptr;
    } else {
      const libxsmm_blasint mm = static_cast<libxsmm_blasint>(rows), nn = static_cast<libxsmm_blasint>(kPanel),
                            kk = static_cast<libxsmm_blasint>(depth), lda = static_cast<libxsmm_blasint>(m),
                            ldb = static_cast<libxsmm_blasint>(n_t > 0 ? n_t : k);
      const S alpha = 1, beta = add ? 1 : 0;
      const int flags = n_t > 0 ? LIBXSMM_GEMM_FLAG_TRANS_B : LIBXSMM_GEMM_FLAG_NONE, prefetch = LIBXSMM_PREFETCH_NONE;
      if constexpr (std::is_same_v<S, float>) {
        return libxsmm_smmdispatch(mm, nn, kk, &lda, &ldb, &lda, &alpha, &beta, &flags, &prefetch);
      } else {
        return libxsmm_dmmdispatch(mm, nn, kk, &lda, &ldb, &lda, &alpha, &beta, &flags, &prefetch);
      }
    }
  }
#else
  using KernelFn = void (*)(const S*, const S*, S*);
  static KernelFn generate(Index, Index, Index, Index, Index, bool) noexcept { return nullptr; }
#endif

  struct Tile {
    Index row = 0, col = 0;  // where the tile starts in W
    KernelFn f = nullptr;
  };
  struct Shape {
    Index m = 0, k = 0;
    Index n_t = 0;  // 0: y = W x; > 0: y += W xᵀ with x of n_t rows
    std::array<Tile, kMaxTiles> tiles{};
    int count = 0;
  };

  // Splits n into `parts` near-equal pieces, multiples of `step` but the last.
  static Index piece(Index n, Index parts, Index step) noexcept {
    const Index size = (n + parts - 1) / parts;
    return std::min(n, (size + step - 1) / step * step);
  }

  // Cuts W into tiles of at most tile_bytes: first rows (in multiples of 16, a vector
  // register's floats on AVX-512), then, when 16 rows of W are already too many bytes,
  // columns too. A row's tiles run in column order; in y = W x the first writes y, the
  // others add to it. False when the path is off or a kernel is not made.
  static bool plan(Shape& shape, Index tile_bytes) noexcept {
    if constexpr (!accelerated()) {
      return false;
    } else {
      constexpr Index kRowStep = 16;
      const Index m = shape.m, k = shape.k, bytes = static_cast<Index>(sizeof(S));
      const Index col_parts = std::max<Index>(1, (std::min(m, kRowStep) * k * bytes + tile_bytes - 1) / tile_bytes);
      const Index depth = piece(k, col_parts, 1);
      const Index row_parts = std::max<Index>(1, (m * depth * bytes + tile_bytes - 1) / tile_bytes);
      const Index rows = piece(m, row_parts, kRowStep);
      for (Index row = 0; row < m; row += rows) {
        for (Index col = 0; col < k; col += depth) {
          if (shape.count == kMaxTiles) return false;
          const bool add = shape.n_t > 0 || col > 0;
          const KernelFn f = generate(std::min(rows, m - row), std::min(depth, k - col), m, k, shape.n_t, add);
          if (f == nullptr) return false;
          shape.tiles[shape.count++] = {row, col, f};
        }
      }
      return true;
    }
  }

  const Shape* find(Index m, Index k, Index n_t) const noexcept {
    for (int i = 0; i < num_shapes_; ++i) {
      if (shapes_[i].m == m && shapes_[i].k == k && shapes_[i].n_t == n_t) return &shapes_[i];
    }
    return nullptr;
  }

  void prepare_shape(Index m, Index k, Index n_t, Index tile_bytes) noexcept {
    if (!accelerated() || find(m, k, n_t) != nullptr || num_shapes_ == kMaxShapes || m <= 0 || k <= 0) return;
    Shape shape{m, k, n_t};
    if (!plan(shape, std::max<Index>(tile_bytes, 1))) shape.count = 0;  // kept: Eigen's, not planned again
    shapes_[num_shapes_++] = shape;
  }

  std::array<Shape, kMaxShapes> shapes_{};
  int num_shapes_ = 0;

  std::unique_ptr<Blocking> blocking_;
  Index max_rows_ = 0, max_cols_ = 0, max_depth_ = 0;
};

/// dst = srcᵀ in 16 × 16 blocks (a block of each fits the registers; Eigen's own
/// transposing copy runs along a column of dst, a strided read per element, and is
/// about 4× slower at the layers' sizes). dst must be src.cols() × src.rows().
template <typename Src, typename Dst>
void transpose_into(const Src& src, Dst&& dst) noexcept {
  constexpr Index b = 16;
  const Index m = src.rows(), n = src.cols();
  BMPC_ASSERT(dst.rows() == n && dst.cols() == m, "transpose_into: shapes do not match");
  const Index m_whole = m / b * b, n_whole = n / b * b;
  for (Index j = 0; j < n_whole; j += b) {
    for (Index i = 0; i < m_whole; i += b) dst.template block<b, b>(j, i) = src.template block<b, b>(i, j).transpose();
  }
  if (m_whole < m) dst.rightCols(m - m_whole) = src.bottomRows(m - m_whole).transpose();
  if (n_whole < n) dst.bottomRows(n - n_whole).leftCols(m_whole) = src.rightCols(n - n_whole).topRows(m_whole).transpose();
}

/// \brief What one thread's training forwards and backwards compute their products
/// with: a Gemm, whose kernels are made on a shape's first use (allocating then), and
/// the scratch of the copy of Wᵀ that turns dx = Wᵀ d into a y = W x product.
/// \tparam S scalar type
template <typename S>
struct TrainingProducts {
  Gemm<S> gemm;  ///< W x, Wᵀ d and d xᵀ

  /// A rows × cols view of the scratch for Wᵀ, grown when too small: the layers of a
  /// network share it without reallocating.
  Eigen::Map<DynamicMatrix<S>> scratch(Index rows, Index cols) {
    if (buffer.size() < rows * cols) buffer.resize(rows * cols);
    return {buffer.data(), rows, cols};
  }
  DynamicVector<S> buffer;  ///< the scratch of scratch()
};

}  // namespace bmpc::nn
