// The layers' product (nn::Gemm) against Eigen's plain product, on whichever kernel this
// build uses (libxsmm's or Eigen's, CMake option BMPC_KERNELS): whole panels, the columns
// left over, matrix-vector products, operands with strides, and weights too large for
// the accelerated path.

#include <catch2/catch.hpp>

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

TEMPLATE_TEST_CASE("Gemm::multiply_add matches Eigen's product", "[nn]", float, double) {
  using S = TestType;
  using Matrix = Eigen::Matrix<S, Eigen::Dynamic, Eigen::Dynamic>;
  const auto [m, k, n] = GENERATE(table<Index, Index, Index>({
      {64, 37, 256},   // four whole panels
      {32, 64, 200},   // three panels and 8 columns left over
      {256, 70, 63},   // fewer columns than a panel
      {384, 134, 129}, // two panels and one column
      {384, 384, 128}, // weights beyond the accelerated path's limit
      {17, 5, 1},      // a matrix-vector product
  }));
  const Matrix w = Matrix::Random(m, k), x = Matrix::Random(k, n), y0 = Matrix::Random(m, n);
  const Matrix expected = y0 + w * x;
  const S tolerance = std::is_same_v<S, float> ? S(1e-5) : S(1e-12);
  for (const bool reserved : {true, false}) {
    Gemm<S> gemm;
    if (reserved) gemm.reserve(512, 512, 512);
    gemm.prepare(m, k);
    Matrix y = y0;
    gemm.multiply_add(w, x, y);
    INFO("m " << m << ", k " << k << ", n " << n << (reserved ? ", reserved" : ", not reserved"));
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
  gemm.multiply_add(w, x_view, y_view);
  CHECK((big_y.topRows(m) - expected).cwiseAbs().maxCoeff() <= tolerance * S(k));
  CHECK(big_y.bottomRows(2).isZero());
}
