// The layers' product (nn::Gemm) against Eigen's plain product, on whichever kernel this
// build uses (libxsmm's or Eigen's, CMake option BMPC_KERNELS): whole panels, the columns
// left over, matrix-vector products, operands with strides, and weights cut into tiles
// (or too finely cut for the accelerated path). y = W x starts from a y of NaNs: a path
// that read y, or added to it, would leave NaNs.

#include <algorithm>
#include <catch2/catch.hpp>
#include <limits>

#include "bmpc/nn/gemm.hpp"

using namespace bmpc::nn;

TEST_CASE("the build uses the kernel its configuration chose", "[nn]") {
#if defined(BMPC_EXPECT_LIBXSMM)
  CHECK(Gemm<float>::accelerated());
  CHECK(Gemm<double>::accelerated());
#else
  CHECK_FALSE(Gemm<float>::accelerated());
#endif
}

TEMPLATE_TEST_CASE("Gemm::multiply matches Eigen's product and overwrites y", "[nn]", float, double) {
  using S = TestType;
  using Matrix = Eigen::Matrix<S, Eigen::Dynamic, Eigen::Dynamic>;
  const auto [m, k, n] = GENERATE(table<Index, Index, Index>({
      {64, 37, 256},   // four whole panels
      {32, 64, 200},   // three panels and 8 columns left over
      {256, 70, 63},   // fewer columns than a panel
      {384, 134, 129}, // two panels and one column
      {384, 384, 128}, // weights cut into tiles
      {17, 5, 1},      // a matrix-vector product
  }));
  const Matrix w = Matrix::Random(m, k), x = Matrix::Random(k, n);
  const Matrix y0 = Matrix::Constant(m, n, std::numeric_limits<S>::quiet_NaN());
  const Matrix expected = w * x;
  const S tolerance = std::is_same_v<S, float> ? S(1e-5) : S(1e-12);
  for (const bool reserved : {true, false}) {
    Gemm<S> gemm;
    if (reserved) gemm.reserve(512, 512, 512);
    gemm.prepare(m, k);
    Matrix y = y0;
    gemm.multiply(w, x, y);
    INFO("m " << m << ", k " << k << ", n " << n << (reserved ? ", reserved" : ", not reserved"));
    CHECK(y.allFinite());
    CHECK((y - expected).cwiseAbs().maxCoeff() <= tolerance * S(k));
  }
  // Operands inside larger matrices (strides other than their rows) take the Eigen path
  // and still give the same product.
  Matrix big_x = Matrix::Random(k + 3, n), big_y = Matrix::Zero(m + 2, n);
  big_x.topRows(k) = x;
  big_y.topRows(m) = y0;
  auto x_view = big_x.topRows(k);
  auto y_view = big_y.topRows(m);
  Gemm<S> gemm(512, 512, 512);
  gemm.prepare(m, k);
  gemm.multiply(w, x_view, y_view);
  CHECK(big_y.topRows(m).allFinite());
  CHECK((big_y.topRows(m) - expected).cwiseAbs().maxCoeff() <= tolerance * S(k));
  CHECK(big_y.bottomRows(2).isZero());
}

TEMPLATE_TEST_CASE("Gemm::multiply_add_transposed gives y + W xᵀ, whole and in tiles", "[nn]", float, double) {
  using S = TestType;
  using Matrix = Eigen::Matrix<S, Eigen::Dynamic, Eigen::Dynamic>;
  // {m, k, n, tile KiB (0: the default)}: W m × k, x n × k, y m × n.
  const auto [m, k, n, tile_kib] = GENERATE(table<Index, Index, Index, Index>({
      {96, 150, 64, 0},    // one panel of y's columns
      {65, 300, 150, 0},   // two panels and 22 columns left over
      {384, 512, 384, 256}, // W cut into tiles
      {80, 40, 24, 0},     // fewer columns than a panel: Eigen's (x's 24 rows cannot hold one)
  }));
  const Matrix w = Matrix::Random(m, k), x = Matrix::Random(n, k), y0 = Matrix::Random(m, n);
  const Matrix expected = y0 + w * x.transpose();
  const S tolerance = std::is_same_v<S, float> ? S(1e-5) : S(1e-12);
  Gemm<S> gemm;
  gemm.prepare_transposed(m, k, n, tile_kib > 0 ? tile_kib * 1024 : Gemm<S>::default_tile_bytes());
  INFO("m " << m << ", k " << k << ", n " << n);
  CHECK((gemm.tiles_transposed(m, k, n) > 0) == (Gemm<S>::accelerated() && n >= Gemm<S>::kPanel));
  if (tile_kib > 0 && Gemm<S>::accelerated()) CHECK(gemm.tiles_transposed(m, k, n) > 1);
  CHECK(gemm.tiles(m, k) == 0);  // the plain product of the same W is another plan
  Matrix y = y0;
  gemm.multiply_add_transposed(w, x, y);
  CHECK((y - expected).cwiseAbs().maxCoeff() <= tolerance * S(k));
}

TEST_CASE("transpose_into copies the transpose, whole blocks and edges", "[nn]") {
  using Matrix = Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic>;
  const auto [m, n] = GENERATE(table<Index, Index>({{64, 48}, {70, 37}, {5, 130}, {16, 16}, {3, 2}}));
  const Matrix src = Matrix::Random(m, n);
  Matrix dst = Matrix::Constant(n, m, std::numeric_limits<float>::quiet_NaN());
  transpose_into(src, dst);
  INFO("m " << m << ", n " << n);
  CHECK(dst == src.transpose());
}

TEMPLATE_TEST_CASE("Gemm cuts large weights into tiles and gives the same product", "[nn]", float, double) {
  // Tiles of W's first columns write y, the tiles after them add to it.
  using S = TestType;
  using Matrix = Eigen::Matrix<S, Eigen::Dynamic, Eigen::Dynamic>;
  // {m, k, n, tile KiB, tiles expected on the accelerated path (float, double)}
  const auto [m, k, n, kib, tiles_float, tiles_double] = GENERATE(table<Index, Index, Index, Index, int, int>({
      {100, 300, 200, 16, 8, 12},  // rows and columns cut, short last tiles, 8 columns left over
      {384, 384, 128, 256, 3, 5},  // the 1M preset's hidden layer as on a 512 KiB L2
      {512, 518, 256, 512, 3, 5},  // the 5M preset's first hidden layer as on a 1 MiB L2
      {384, 384, 64, 1, 0, 0},     // more tiles than a shape may have: Eigen's kernel
  }));
  const Matrix w = Matrix::Random(m, k), x = Matrix::Random(k, n);
  const Matrix y0 = Matrix::Constant(m, n, std::numeric_limits<S>::quiet_NaN());
  const Matrix expected = w * x;
  const S tolerance = std::is_same_v<S, float> ? S(1e-5) : S(1e-12);
  Gemm<S> gemm(512, 512, 520);
  gemm.prepare(m, k, kib * 1024);
  const int tiles = std::is_same_v<S, float> ? tiles_float : tiles_double;
  CHECK(gemm.tiles(m, k) == (Gemm<S>::accelerated() ? tiles : 0));
  Matrix y = y0;
  gemm.multiply(w, x, y);
  INFO("m " << m << ", k " << k << ", n " << n << ", tiles of " << kib << " KiB");
  CHECK(y.allFinite());
  CHECK((y - expected).cwiseAbs().maxCoeff() <= tolerance * S(k));
}

TEST_CASE("Gemm's default tile holds half the L2 cache", "[nn]") {
  const Index half_l2 = std::max<Index>(Eigen::l2CacheSize() / 2, 64 * 1024);
  CHECK(Gemm<float>::default_tile_bytes() == half_l2);
  Gemm<float> by_default(384, 256, 384), explicitly(384, 256, 384);
  by_default.prepare(384, 384);
  explicitly.prepare(384, 384, half_l2);
  CHECK(by_default.tiles(384, 384) == explicitly.tiles(384, 384));
  CHECK(by_default.tiles(384, 384) >= (Gemm<float>::accelerated() ? 1 : 0));
  // No tile size at all: tiles of a single column, not a division by zero.
  Gemm<float> thin(8, 128, 8);
  thin.prepare(8, 8, 0);
  CHECK(thin.tiles(8, 8) == (Gemm<float>::accelerated() ? 8 : 0));
  const Eigen::MatrixXf w = Eigen::MatrixXf::Random(8, 8), x = Eigen::MatrixXf::Random(8, 128);
  Eigen::MatrixXf y = Eigen::MatrixXf::Constant(8, 128, std::numeric_limits<float>::quiet_NaN());
  thin.multiply(w, x, y);
  CHECK(y.allFinite());
  CHECK((y - w * x).cwiseAbs().maxCoeff() <= 1e-5f * 8);
}
