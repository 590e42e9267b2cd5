#pragma once
/// \file
/// \brief bf16 products: y = bf16(W) bf16(x) with fp32 accumulation, emulated on every
/// CPU and with `vdpbf16ps` where the CPU has AVX512-BF16.
///
/// The numerics are defined by the emulated product: W and x are rounded to bf16 (round
/// to nearest, ties to even; NaN kept a quiet NaN; fp32 subnormals taken as zero, as the
/// AVX512-BF16 conversion does), their products are exact in fp32, and the sums are
/// rounded in fp32. The hardware kernel computes the same sums in another order, so the
/// two agree within the bound of fp32 summation, `agreement_bound`; the kernel checks
/// itself against the emulated product before its first use (`choose_kernel`).
/// W is converted once (`Bf16Weights::assign`, e.g. once per update), x on every product.

#include <Eigen/Core>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <memory>
#include <utility>
#include <vector>

#include "bmpc/core/macros.hpp"
#include "bmpc/math/random.hpp"
#include "bmpc/nn/gemm.hpp"
#include "bmpc/nn/precision.hpp"
#include "bmpc/nn/tensor.hpp"

#if defined(__x86_64__) && (defined(__GNUC__) || defined(__clang__))
#include <immintrin.h>
#define BMPC_BF16_KERNEL 1
#define BMPC_BF16_TARGET __attribute__((target("avx512f,avx512bw,avx512vl,avx512bf16")))
#endif

namespace bmpc::nn {

/// The bits of a bf16 number: the upper half of an fp32 one.
using Bf16 = std::uint16_t;

/// x rounded to bf16: to nearest, ties to even; NaN stays a quiet NaN of the same sign;
/// subnormals become zeros of the same sign (as `vcvtneps2bf16`).
inline Bf16 to_bf16(float x) noexcept {
  std::uint32_t bits;
  std::memcpy(&bits, &x, sizeof bits);
  if ((bits & 0x7f800000u) == 0) return static_cast<Bf16>((bits >> 16) & 0x8000u);  // zero, subnormal
  if ((bits & 0x7fffffffu) > 0x7f800000u) return static_cast<Bf16>((bits >> 16) | 0x0040u);  // NaN
  bits += 0x7fffu + ((bits >> 16) & 1u);
  return static_cast<Bf16>(bits >> 16);
}

/// The fp32 value of a bf16 number (exact).
inline float from_bf16(Bf16 b) noexcept {
  const std::uint32_t bits = std::uint32_t{b} << 16;
  float x;
  std::memcpy(&x, &bits, sizeof x);
  return x;
}

/// x rounded to bf16 and back: the value the bf16 products use.
inline float bf16_rounded(float x) noexcept { return from_bf16(to_bf16(x)); }

/// Which kernel computes a bf16 product.
enum class Bf16Kernel {
  emulated,  ///< fp32 products of the rounded operands (any CPU)
  hardware,  ///< `vdpbf16ps` (AVX512-BF16)
};

/// Whether this CPU has AVX512-BF16 and this build has the kernel for it (x86-64).
inline bool bf16_hardware_available() noexcept {
#if defined(BMPC_BF16_KERNEL)
  static const bool available = __builtin_cpu_supports("avx512f") && __builtin_cpu_supports("avx512bw") &&
                                __builtin_cpu_supports("avx512vl") && __builtin_cpu_supports("avx512bf16");
  return available;
#else
  return false;
#endif
}

/// \brief A weight matrix W (m × k, column-major fp32) in bf16, in the layout of the
/// kernel it is made for: the rounded values as fp32 (emulated), or the pairs of
/// adjacent columns packed for `vdpbf16ps` (hardware: 16 rows × one pair in 64 bytes,
/// rows padded to 16 and k to even with zeros; half the bytes of W).
class Bf16Weights {
 public:
  Bf16Weights() = default;
  /// Converts `w` (m × k, column-major) for `kernel` (the emulated one where this CPU
  /// lacks the hardware one); allocates only when the shape grows.
  void assign(const float* w, Index m, Index k, Bf16Kernel kernel) {
    if (kernel == Bf16Kernel::hardware && !bf16_hardware_available()) kernel = Bf16Kernel::emulated;
    m_ = m;
    k_ = k;
    kernel_ = kernel;
    if (kernel == Bf16Kernel::emulated) {
      rounded_.resize(m, k);
      for (Index i = 0; i < m * k; ++i) rounded_.data()[i] = bf16_rounded(w[i]);
      packed_.clear();
      return;
    }
    rounded_.resize(0, 0);
    const Index blocks = row_blocks(), pairs = this->pairs();
    packed_.assign(static_cast<std::size_t>(blocks * pairs * 16), 0u);
    for (Index b = 0; b < blocks; ++b) {
      for (Index p = 0; p < pairs; ++p) {
        std::uint32_t* lanes = packed_.data() + (b * pairs + p) * 16;
        for (Index r = 0; r < 16 && b * 16 + r < m; ++r) {
          const Index row = b * 16 + r;
          const std::uint32_t lo = to_bf16(w[2 * p * m + row]);
          const std::uint32_t hi = 2 * p + 1 < k ? to_bf16(w[(2 * p + 1) * m + row]) : 0u;
          lanes[r] = lo | (hi << 16);
        }
      }
    }
  }
  bool empty() const noexcept { return m_ == 0; }  ///< nothing assigned yet
  Bf16Kernel kernel() const noexcept { return kernel_; }  ///< the kernel it is laid out for
  Index rows() const noexcept { return m_; }   ///< m
  Index cols() const noexcept { return k_; }   ///< k
  Index row_blocks() const noexcept { return (m_ + 15) / 16; }  ///< blocks of 16 rows
  Index pairs() const noexcept { return (k_ + 1) / 2; }         ///< pairs of columns
  /// The rounded values, m × k (emulated kernel).
  const DynamicMatrix<float>& rounded() const noexcept { return rounded_; }
  /// The packed pairs: block b's pair p is the 16 lanes at (b · pairs() + p) · 16 (hardware kernel).
  const std::uint32_t* packed() const noexcept { return packed_.data(); }
  /// Bytes held: what the kernel reads of W.
  Index bytes() const noexcept {
    return static_cast<Index>(packed_.size() * sizeof(std::uint32_t)) + rounded_.size() * Index{sizeof(float)};
  }

 private:
  Index m_ = 0, k_ = 0;
  Bf16Kernel kernel_ = Bf16Kernel::emulated;
  DynamicMatrix<float> rounded_;
  std::vector<std::uint32_t> packed_;
};

/// \brief y = bf16(W) bf16(x) on one kernel, allocation-free once reserved.
///
/// Not thread-safe: one per thread, as Gemm.
class Bf16Product {
 public:
  Bf16Product() = default;
  /// Scratch for x of up to max_k × max_n, and the fp32 products (emulated path) of up
  /// to max_m rows.
  Bf16Product(Index max_m, Index max_k, Index max_n) { reserve(max_m, max_k, max_n); }
  /// Allocates the scratch (see the constructor).
  void reserve(Index max_m, Index max_k, Index max_n) {
    x_rounded_.resize(max_k, max_n);
    x_pairs_.assign(static_cast<std::size_t>((max_k + 1) / 2 * max_n), 0u);
    gemm_.reserve(max_m, max_n, max_k);
    max_k_ = max_k;
    max_n_ = max_n;
  }
  /// Whether the scratch takes x of k × n.
  bool fits(Index k, Index n) const noexcept { return k <= max_k_ && n <= max_n_; }
  /// Prepares the emulated path's fp32 kernel for an m × k W (as Gemm::prepare).
  void prepare(Index m, Index k) noexcept { gemm_.prepare(m, k); }

  /// y (m × n, column-major, leading dimension m) = bf16(W) bf16(x), x k × n
  /// (column-major, leading dimension k), on the kernel `w` is laid out for; n ≤ the
  /// reserved max_n.
  void multiply(const Bf16Weights& w, const float* x, Index n, float* y) noexcept {
    multiply(w, x, w.cols(), n, y, w.rows());
  }
  /// The same with leading dimensions ldx ≥ k of x and ldy ≥ m of y.
  void multiply(const Bf16Weights& w, const float* x, Index ldx, Index n, float* y, Index ldy) noexcept {
    const Index m = w.rows(), k = w.cols();
    BMPC_ASSERT(k <= max_k_ && n <= max_n_, "Bf16Product: more than the reserved scratch");
#if defined(BMPC_BF16_KERNEL)
    if (w.kernel() == Bf16Kernel::hardware) {
      pack_pairs(x, k, ldx, n, x_pairs_.data());
      hardware_multiply(w, x_pairs_.data(), n, y, ldy);
      return;
    }
#endif
    Eigen::Map<DynamicMatrix<float>> xr(x_rounded_.data(), k, n);  // contiguous, for the kernel
    for (Index j = 0; j < n; ++j) {
      for (Index i = 0; i < k; ++i) xr(i, j) = bf16_rounded(x[j * ldx + i]);
    }
    Eigen::Map<DynamicMatrix<float>, 0, Eigen::OuterStride<>> ym(y, m, n, Eigen::OuterStride<>(ldy));
    gemm_.multiply(w.rounded(), xr, ym);
  }

 private:
#if defined(BMPC_BF16_KERNEL)
  // x (k × n) to bf16 pairs, column by column: pair p of column j is x(2p, j) in the low
  // and x(2p + 1, j) in the high half of word j · (k + 1) / 2 + p.
  BMPC_BF16_TARGET static void pack_pairs(const float* x, Index k, Index ldx, Index n, std::uint32_t* out) noexcept {
    const Index pairs = (k + 1) / 2;
    for (Index j = 0; j < n; ++j) {
      const float* col = x + j * ldx;
      Bf16* dst = reinterpret_cast<Bf16*>(out + j * pairs);
      Index i = 0;
      for (; i + 32 <= k; i += 32) {
        const __m512 lo = _mm512_loadu_ps(col + i), hi = _mm512_loadu_ps(col + i + 16);
        _mm512_storeu_si512(dst + i, (__m512i)_mm512_cvtne2ps_pbh(hi, lo));
      }
      if (i < k) {
        const Index left = k - i;
        const __mmask16 lo_mask = static_cast<__mmask16>(left >= 16 ? 0xffff : (1u << left) - 1);
        const __mmask16 hi_mask = static_cast<__mmask16>(left <= 16 ? 0 : (1u << (left - 16)) - 1);
        const __m512 lo = _mm512_maskz_loadu_ps(lo_mask, col + i), hi = _mm512_maskz_loadu_ps(hi_mask, col + i + 16);
        const Index words = (left + 1) / 2;  // the padding half of an odd k is the zero loaded
        _mm512_mask_storeu_epi32(dst + i, static_cast<__mmask16>((1u << words) - 1),
                                 (__m512i)_mm512_cvtne2ps_pbh(hi, lo));
      }
    }
  }

  // R blocks of 16 rows × C columns of y, the sum over every pair of W's columns.
  template <int R, int C>
  BMPC_BF16_TARGET static void tile(const std::uint32_t* w, Index pairs, const std::uint32_t* x, float* y, Index ldy,
                                    __mmask16 last_mask) noexcept {
    __m512 acc[R][C];
    for (int r = 0; r < R; ++r) {
      for (int c = 0; c < C; ++c) acc[r][c] = _mm512_setzero_ps();
    }
    for (Index p = 0; p < pairs; ++p) {
      __m512i wv[R];
      for (int r = 0; r < R; ++r) wv[r] = _mm512_loadu_si512(w + (r * pairs + p) * 16);
      for (int c = 0; c < C; ++c) {
        const __m512i xv = _mm512_set1_epi32(static_cast<int>(x[c * pairs + p]));
        for (int r = 0; r < R; ++r) acc[r][c] = _mm512_dpbf16_ps(acc[r][c], (__m512bh)wv[r], (__m512bh)xv);
      }
    }
    for (int r = 0; r < R; ++r) {
      const __mmask16 mask = r + 1 == R ? last_mask : static_cast<__mmask16>(0xffff);
      for (int c = 0; c < C; ++c) _mm512_mask_storeu_ps(y + c * ldy + r * 16, mask, acc[r][c]);
    }
  }

  static constexpr int kBlocks = 4;   // row blocks of 16 per tile: 64 rows
  static constexpr int kColumns = 6;  // columns per tile: 24 accumulators, 4 weight registers

  using TileFn = void (*)(const std::uint32_t*, Index, const std::uint32_t*, float*, Index, __mmask16);
  template <int R, int... C>
  static constexpr std::array<TileFn, kColumns> tiles_of(std::integer_sequence<int, C...>) {
    return {&tile<R, C + 1>...};
  }
  template <int... R>
  static constexpr std::array<std::array<TileFn, kColumns>, kBlocks> all_tiles(std::integer_sequence<int, R...>) {
    return {tiles_of<R + 1>(std::make_integer_sequence<int, kColumns>{})...};
  }

  // Strips of 64 rows, each over every column: a strip of W (64 × k bf16) stays in the
  // cache while the columns of x stream by.
  static void hardware_multiply(const Bf16Weights& w, const std::uint32_t* x, Index n, float* y, Index ldy) noexcept {
    static constexpr auto table = all_tiles(std::make_integer_sequence<int, kBlocks>{});
    const Index m = w.rows(), pairs = w.pairs(), blocks = w.row_blocks();
    for (Index b = 0; b < blocks; b += kBlocks) {
      const int strip = static_cast<int>(std::min<Index>(kBlocks, blocks - b));
      const Index rows_left = m - (b + strip - 1) * 16;
      const __mmask16 last_mask = static_cast<__mmask16>(rows_left >= 16 ? 0xffff : (1u << rows_left) - 1);
      const std::uint32_t* w_strip = w.packed() + b * pairs * 16;
      for (Index j = 0; j < n; j += kColumns) {
        const int cols = static_cast<int>(std::min<Index>(kColumns, n - j));
        table[strip - 1][cols - 1](w_strip, pairs, x + j * pairs, y + j * ldy + b * 16, ldy, last_mask);
      }
    }
  }
#endif

  DynamicMatrix<float> x_rounded_;
  std::vector<std::uint32_t> x_pairs_;
  Gemm<float> gemm_;
  Index max_k_ = 0, max_n_ = 0;
};

/// \brief A value on the heap that is copied with its owner (a deep copy), moved
/// without allocating, and null by default.
template <typename T>
class DeepCopy {
 public:
  DeepCopy() = default;  ///< null
  /// A copy of `other`'s value (null if it holds none).
  DeepCopy(const DeepCopy& other) : p_(other.p_ ? std::make_unique<T>(*other.p_) : nullptr) {}
  /// A copy of `other`'s value in place of this one's.
  DeepCopy& operator=(const DeepCopy& other) {
    if (this != &other) p_ = other.p_ ? std::make_unique<T>(*other.p_) : nullptr;
    return *this;
  }
  DeepCopy(DeepCopy&&) noexcept = default;             ///< takes the value
  DeepCopy& operator=(DeepCopy&&) noexcept = default;  ///< takes the value
  explicit operator bool() const noexcept { return p_ != nullptr; }  ///< whether it holds a value
  T* get() const noexcept { return p_.get(); }                       ///< the value, or nullptr
  T* operator->() const noexcept { return p_.get(); }                ///< the value
  void reset(T* value = nullptr) noexcept { p_.reset(value); }       ///< takes `value`

 private:
  std::unique_ptr<T> p_;
};

/// \brief One layer's product in bf16, for a layer's forward in place of its Gemm: the
/// layer passes its fp32 W, and the product uses `weights`, W's bf16 form.
struct Bf16LayerProduct {
  Bf16Product* product = nullptr;       ///< the workspace's scratch
  const Bf16Weights* weights = nullptr; ///< the layer's W in bf16, for the kernel that computes it

  /// y = bf16(W) bf16(x); `w` (the fp32 W) only gives the shape to check.
  template <typename W, typename X, typename Y>
  void multiply([[maybe_unused]] const W& w, const X& x, Y& y) noexcept {
    BMPC_ASSERT(w.rows() == weights->rows() && w.cols() == weights->cols() && x.rows() == w.cols() &&
                    y.rows() == w.rows() && y.cols() == x.cols(),
                "Bf16LayerProduct: shapes do not match");
    BMPC_ASSERT((x.rows() == 1 || x.rowStride() == 1) && (y.rows() == 1 || y.rowStride() == 1),
                "Bf16LayerProduct: columns of contiguous values");
    product->multiply(*weights, x.data(), x.colStride(), x.cols(), y.data(), y.colStride());
  }
};

/// The bound within which the hardware and emulated products of one element agree: the
/// error of summing k exact products in fp32 in two orders, 2 · k · 2⁻²⁴ · Σ |wᵢ xᵢ|
/// (the sum of the magnitudes of that element's products, from bf16(W) and bf16(x)).
inline float agreement_bound(Index k, float magnitude_sum) noexcept {
  return 2.0f * static_cast<float>(k) * 0x1p-24f * magnitude_sum;
}

/// The kernel bf16 products should use here: the hardware one where the CPU has it and
/// it agreed with the emulated product (within agreement_bound) on a random problem
/// with a short row strip, an odd k and leftover columns on its first use; the emulated
/// one otherwise, with a warning on stderr if the hardware kernel disagreed.
inline Bf16Kernel choose_bf16_kernel() {
  static const Bf16Kernel chosen = [] {
    if (!bf16_hardware_available()) return Bf16Kernel::emulated;
    constexpr Index m = 70, k = 53, n = 7;  // a short second strip, the upper half of a pair tail
    Rng rng(20261222);
    DynamicMatrix<float> w(m, k), x(k, n);
    for (Index i = 0; i < w.size(); ++i) w.data()[i] = static_cast<float>(rng.normal());
    for (Index i = 0; i < x.size(); ++i) x.data()[i] = static_cast<float>(rng.normal());
    Bf16Weights on_emulated, on_hardware;
    on_emulated.assign(w.data(), m, k, Bf16Kernel::emulated);
    on_hardware.assign(w.data(), m, k, Bf16Kernel::hardware);
    Bf16Product product(m, k, n);
    DynamicMatrix<float> emulated = DynamicMatrix<float>::Zero(m, n), hardware = emulated;
    product.multiply(on_emulated, x.data(), n, emulated.data());
    product.multiply(on_hardware, x.data(), n, hardware.data());
    for (Index j = 0; j < n; ++j) {
      for (Index i = 0; i < m; ++i) {
        float magnitude = 0;
        for (Index t = 0; t < k; ++t) magnitude += std::abs(on_emulated.rounded()(i, t) * bf16_rounded(x(t, j)));
        if (!(std::abs(hardware(i, j) - emulated(i, j)) <= agreement_bound(k, magnitude))) {
          std::fprintf(stderr,
                       "bmpc: the AVX512-BF16 kernel disagrees with the emulated bf16 product (%g against %g); "
                       "bf16 products use the emulated kernel\n",
                       static_cast<double>(hardware(i, j)), static_cast<double>(emulated(i, j)));
          return Bf16Kernel::emulated;
        }
      }
    }
    return Bf16Kernel::hardware;
  }();
  return chosen;
}

}  // namespace bmpc::nn
