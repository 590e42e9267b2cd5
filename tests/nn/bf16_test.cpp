// bf16 products (nn/bf16.hpp): the rounding, the emulated product against a double
// reference of the rounded operands, and the AVX512-BF16 kernel against the emulated one
// (run by its own ctest test, reported as skipped on a CPU without the instruction).

#include <catch2/catch.hpp>
#include <cmath>
#include <iostream>
#include <limits>

#include "bmpc/nn/bf16.hpp"

using namespace bmpc::nn;
using Matrix = DynamicMatrix<float>;

namespace {

float bits_to_float(std::uint32_t bits) {
  float x;
  std::memcpy(&x, &bits, sizeof x);
  return x;
}

Matrix random_matrix(Index rows, Index cols, bmpc::Rng& rng) {
  Matrix out(rows, cols);
  for (Index i = 0; i < out.size(); ++i) out.data()[i] = static_cast<float>(rng.normal());
  return out;
}

// The element-wise bound of agreement_bound, from the rounded operands.
Matrix bounds(const Bf16Weights& w, const Matrix& x) {
  const Matrix xr = x.unaryExpr([](float v) { return bf16_rounded(v); });
  const Matrix magnitude = w.rounded().cwiseAbs() * xr.cwiseAbs();
  return magnitude.unaryExpr([&](float s) { return agreement_bound(w.cols(), s); });
}

// {m, k, n}: short row blocks, odd k, leftover columns, and the presets' widths.
// k = 24 and 53 leave 24 and 21 values after whole 32-value blocks: the upper half of a
// pair's tail.
const auto kShapes = {std::array<Index, 3>{45, 37, 7}, {64, 64, 256}, {100, 301, 65}, {16, 1, 3}, {384, 384, 64},
                      {512, 518, 13}, {1, 5, 1}, {100, 24, 9}, {70, 53, 31}};

}  // namespace

TEST_CASE("bf16 rounding is to nearest, ties to even, and keeps what it cannot round", "[nn]") {
  CHECK(to_bf16(1.0f) == 0x3f80);
  CHECK(to_bf16(-2.5f) == 0xc020);
  CHECK(to_bf16(1.0f + 0x1p-8f) == 0x3f80);         // a tie: to the even 1
  CHECK(to_bf16(1.0f + 3 * 0x1p-8f) == 0x3f82);     // a tie: to the even 1 + 2⁻⁶
  CHECK(to_bf16(1.0f + 0x1p-8f + 0x1p-20f) == 0x3f81);  // past the tie: up
  CHECK(to_bf16(std::numeric_limits<float>::infinity()) == 0x7f80);
  CHECK(to_bf16(-std::numeric_limits<float>::infinity()) == 0xff80);
  CHECK(to_bf16(std::numeric_limits<float>::max()) == 0x7f80);  // rounds up past the largest bf16
  CHECK(to_bf16(-0.0f) == 0x8000);
  CHECK(to_bf16(bits_to_float(0x00400000u)) == 0x0000);  // a subnormal: zero
  CHECK(to_bf16(bits_to_float(0x80000001u)) == 0x8000);  // with its sign
  CHECK(std::isnan(from_bf16(to_bf16(std::numeric_limits<float>::quiet_NaN()))));
  CHECK(std::isnan(from_bf16(to_bf16(bits_to_float(0x7f800001u)))));  // a NaN that rounding would make infinite
  bmpc::Rng rng(3);
  for (int i = 0; i < 1000; ++i) {
    const float x = static_cast<float>(rng.normal() * 100);
    const float r = bf16_rounded(x);
    CHECK(std::abs(r - x) <= std::abs(x) * 0x1p-8f);  // half an ulp of 8 significant bits
    CHECK(bf16_rounded(r) == r);
  }
}

TEST_CASE("the emulated bf16 product is the fp32 sum of the rounded operands' products", "[nn]") {
  bmpc::Rng rng(11);
  for (const auto& [m, k, n] : kShapes) {
    const Matrix w = random_matrix(m, k, rng), x = random_matrix(k, n, rng);
    Bf16Weights weights;
    weights.assign(w.data(), m, k, Bf16Kernel::emulated);
    CHECK(weights.rounded() == w.unaryExpr([](float v) { return bf16_rounded(v); }));
    CHECK(weights.bytes() == m * k * 4);
    Bf16Product product(m, k, n);
    product.prepare(m, k);
    Matrix y = Matrix::Constant(m, n, std::numeric_limits<float>::quiet_NaN());  // overwritten, not read
    product.multiply(weights, x.data(), n, y.data());
    const Eigen::MatrixXd reference =
        weights.rounded().cast<double>() * x.unaryExpr([](float v) { return bf16_rounded(v); }).cast<double>();
    const Matrix bound = bounds(weights, x).array() + 1e-6f;
    INFO("m " << m << ", k " << k << ", n " << n);
    CHECK(((y.cast<double>() - reference).cwiseAbs().cast<float>().array() <= bound.array()).all());
    // Against the fp32 product, bf16 is off by about 2⁻⁸ of the magnitudes.
    const Matrix fp32 = w * x;
    CHECK((y - fp32).cwiseAbs().maxCoeff() <= 0x1p-7f * (w.cwiseAbs() * x.cwiseAbs()).maxCoeff());
  }
}

// Hidden: its ctest test (tests/CMakeLists.txt) names it and reads "SKIPPED" as skipped.
TEST_CASE("the hardware kernel is chosen exactly where the CPU has it, and weights for it are laid out for what runs", "[nn]") {
  CHECK(choose_bf16_kernel() == (bf16_hardware_available() ? Bf16Kernel::hardware : Bf16Kernel::emulated));
  const Matrix w = Matrix::Ones(3, 4);
  Bf16Weights weights;
  weights.assign(w.data(), 3, 4, Bf16Kernel::hardware);
  CHECK(weights.kernel() == (bf16_hardware_available() ? Bf16Kernel::hardware : Bf16Kernel::emulated));
  Bf16Product product(3, 4, 2);
  const Matrix x = Matrix::Ones(4, 2);
  Matrix y = Matrix::Constant(3, 2, std::numeric_limits<float>::quiet_NaN());
  product.multiply(weights, x.data(), 2, y.data());
  CHECK(y == Matrix::Constant(3, 2, 4.0f));
}

TEST_CASE("the bf16 product takes operands inside larger matrices", "[nn]") {
  bmpc::Rng rng(13);
  const Index m = 37, k = 29, n = 11;
  const Matrix w = random_matrix(m, k, rng);
  Matrix big_x = random_matrix(k + 5, n, rng), big_y = Matrix::Zero(m + 3, n);
  for (const Bf16Kernel kernel : {Bf16Kernel::emulated, Bf16Kernel::hardware}) {
    Bf16Weights weights, reference_weights;
    weights.assign(w.data(), m, k, kernel);
    reference_weights.assign(w.data(), m, k, Bf16Kernel::emulated);
    Bf16Product product(m, k, n);
    big_y.setZero();
    big_y.topRows(m).setConstant(std::numeric_limits<float>::quiet_NaN());
    product.multiply(weights, big_x.data(), k + 5, n, big_y.data(), m + 3);
    const Matrix x = big_x.topRows(k);
    Matrix expected(m, n);
    product.multiply(reference_weights, x.data(), n, expected.data());
    INFO((weights.kernel() == Bf16Kernel::hardware ? "hardware" : "emulated"));
    CHECK(((big_y.topRows(m) - expected).cwiseAbs().array() <= bounds(reference_weights, x).array() + 1e-6f).all());
    CHECK(big_y.bottomRows(3).isZero());
  }
}

TEST_CASE("the AVX512-BF16 kernel agrees with the emulated bf16 product", "[.][bf16-hardware]") {
  if (!bf16_hardware_available()) {
    std::cout << "SKIPPED: this CPU has no AVX512-BF16 (or this build has no kernel for it)\n";
    return;
  }
  bmpc::Rng rng(12);
  for (const auto& [m, k, n] : kShapes) {
    const Matrix w = random_matrix(m, k, rng), x = random_matrix(k, n, rng);
    const Matrix y0 = Matrix::Constant(m, n, std::numeric_limits<float>::quiet_NaN());
    Bf16Weights on_emulated, on_hardware;
    on_emulated.assign(w.data(), m, k, Bf16Kernel::emulated);
    on_hardware.assign(w.data(), m, k, Bf16Kernel::hardware);
    CHECK(on_hardware.bytes() == (m + 15) / 16 * 16 * ((k + 1) / 2) * 4);  // half of W, padded
    Bf16Product product(m, k, n);
    product.prepare(m, k);
    Matrix emulated = y0, hardware = y0;
    product.multiply(on_emulated, x.data(), n, emulated.data());
    product.multiply(on_hardware, x.data(), n, hardware.data());
    const Matrix bound = bounds(on_emulated, x).array() + 1e-6f;
    INFO("m " << m << ", k " << k << ", n " << n);
    CHECK(((hardware - emulated).cwiseAbs().array() <= bound.array()).all());
  }
  // The conversion of x: with W the identity, the kernel's y is bf16(x) exactly, ties,
  // subnormals and large values included.
  const Index k = 40;
  Matrix x = random_matrix(k, 3, rng) * 1000.0f;
  x(0, 0) = 1.0f + 0x1p-8f;
  x(1, 0) = 1.0f + 3 * 0x1p-8f;
  x(2, 0) = bits_to_float(0x00400000u);
  x(3, 0) = -bits_to_float(0x00000001u);
  x(4, 0) = 3.0e38f;
  const Matrix identity = Matrix::Identity(k, k);
  Bf16Weights weights;
  weights.assign(identity.data(), k, k, Bf16Kernel::hardware);
  Bf16Product product(k, k, 3);
  Matrix y = Matrix::Zero(k, 3);
  product.multiply(weights, x.data(), 3, y.data());
  CHECK(y == x.unaryExpr([](float v) { return bf16_rounded(v); }));
}
