#pragma once
/// \file
/// \brief Activations (Identity, Mish, SimNorm) as in-place functions on a batch, and
/// `Activation<Act, Width>`, which makes one a parameter-free layer.

#include <Eigen/Core>
#include <algorithm>
#include <cmath>
#include <cstddef>
#include <type_traits>

#include "bmpc/core/macros.hpp"
#include "bmpc/math/random.hpp"
#include "bmpc/nn/gemm.hpp"
#include "bmpc/nn/init.hpp"
#include "bmpc/nn/tensor.hpp"

namespace bmpc::nn {

/// \brief No activation (the last layer of the reward, value and policy nets).
struct Identity {
  /// Backward does not read the activation's input.
  static constexpr bool needs_input = false;
  /// Any width is accepted: always true.
  template <int Width>
  static constexpr bool check_width() { return true; }
  /// Leaves x unchanged.
  template <typename X>
  static void forward(X&& /*x*/) noexcept {}
  /// Leaves a column unchanged.
  template <typename Col>
  static void forward_column(Col& /*column*/) noexcept {}
  /// Leaves the gradient unchanged.
  template <typename In, typename Out, typename D>
  static void backward(const In& /*in*/, const Out& /*out*/, D&& /*d*/) noexcept {}
};

/// \brief Mish (Misra, 2019): `mish(x) = x · tanh(softplus(x))`.
///
/// Uses tanh(log(1 + eˣ)) = n / (n + 2) with n = eˣ(eˣ + 2), exact up to rounding; for
/// x > 20 that ratio is 1 in double precision, so eˣ is capped there to avoid inf / inf.
struct Mish {
  /// Backward reads the activation's input (a NormedLinear keeps mish' of it instead:
  /// forward_column_with_slope).
  static constexpr bool needs_input = true;
  /// Any width is accepted: always true.
  template <int Width>
  static constexpr bool check_width() { return true; }

  /// x ← mish(x), elementwise and in place.
  template <typename X>
  static void forward(X&& x) noexcept {
    using S = typename std::decay_t<X>::Scalar;
    for_each_chunk(x.rows(), x.cols(), [&](Index j, Index i, Index len) {
      apply<Chunk<S>>(x.col(j).segment(i, len).array());
    });
  }

  /// One column of compile-time size (a layer's column after its LayerNorm), in place:
  /// the same arithmetic as forward.
  template <typename Col>
  BMPC_FLATTEN static void forward_column(Col& a) noexcept {
    apply<Eigen::Array<typename Col::Scalar, Col::RowsAtCompileTime, 1>>(a);
  }

  /// forward_column, also writing mish'(x) of each x of the column into `slope` (what
  /// a training forward keeps for backward): one exponential for both, and the same
  /// arithmetic as forward and backward.
  template <typename Col, typename Slope>
  BMPC_FLATTEN static void forward_column_with_slope(Col& a, Slope&& slope) noexcept {
    using S = typename Col::Scalar;
    using Tmp = Eigen::Array<S, Col::RowsAtCompileTime, 1>;
    const Tmp e = a.min(S(20)).exp();
    const Tmp n = e * (e + S(2));
    const Tmp t = n / (n + S(2));
    slope = t + a * (S(1) - t * t) * (e / (e + S(1)));
    a = a * n / (n + S(2));
  }

  /// d ← d ⊙ mish'(in), mish'(x) = t + x (1 - t²) σ(x), t = tanh(softplus(x)).
  template <typename In, typename Out, typename D>
  static void backward(const In& in, const Out& /*out*/, D&& d) noexcept {
    using S = typename std::decay_t<D>::Scalar;
    for_each_chunk(d.rows(), d.cols(), [&](Index j, Index i, Index len) {
      const auto x = in.col(j).segment(i, len).array();
      const Chunk<S> e = x.min(S(20)).exp();
      const Chunk<S> n = e * (e + S(2));
      const Chunk<S> t = n / (n + S(2));
      const Chunk<S> sigmoid = e / (e + S(1));
      d.col(j).segment(i, len).array() *= t + x * (S(1) - t * t) * sigmoid;
    });
  }

 private:
  // Intermediate values live in stack arrays of at most kChunk scalars: the batch's
  // rows are run-time sized (nn::Batch), and a run-time-sized temporary would be a heap
  // allocation on every call.
  static constexpr Index kChunk = 64;
  template <typename S>
  using Chunk = Eigen::Array<S, Eigen::Dynamic, 1, Eigen::ColMajor, kChunk, 1>;

  // a ← mish(a), with intermediate values of type Tmp; e = exp(min(a, 20)), n = e (e + 2).
  template <typename Tmp, typename A>
  static void apply(A&& a) noexcept {
    using S = typename std::decay_t<A>::Scalar;
    const Tmp e = a.min(S(20)).exp();
    const Tmp n = e * (e + S(2));
    a = a * n / (n + S(2));
  }

  // Calls f(column, first row, rows) for every column and every run of ≤ kChunk rows.
  template <typename F>
  static void for_each_chunk(Index rows, Index cols, F&& f) {
    for (Index j = 0; j < cols; ++j) {
      for (Index i = 0; i < rows; i += kChunk) f(j, i, std::min(kChunk, rows - i));
    }
  }
};

/// \brief SimNorm (Lovett et al., used by TD-MPC2): softmax inside each group of
/// `Group` consecutive features.
/// \tparam Group the group size (8 in docs/algorithm.md §1.1).
template <int Group>
struct SimNorm {
  static_assert(Group > 0, "bmpc::nn::SimNorm<Group>: the group size must be positive");
  static constexpr bool needs_input = false;  ///< backward reads only the output
  static constexpr int group = Group;         ///< features per softmax group

  /// Fails to compile unless Width is a multiple of Group; true otherwise.
  template <int Width>
  static constexpr bool check_width() {
    static_assert(Width % Group == 0,
                  "bmpc::nn::SimNorm<Group>: the layer width must be a multiple of the "
                  "SimNorm group size");
    return true;
  }

  /// Softmax over each group of Group consecutive features of every column, in place.
  template <typename X>
  static void forward(X&& x) noexcept {
    using S = typename std::decay_t<X>::Scalar;
    for (Index j = 0; j < x.cols(); ++j) {
      if constexpr (in_registers<S>()) {
        BMPC_ASSERT(x.innerStride() == 1 && x.rows() % Group == 0, "SimNorm: contiguous columns of whole groups");
        softmax_in_registers(x.col(j).data(), x.rows());
      } else {
        auto col = x.col(j).array();
        for (Index g = 0; g < x.rows(); g += Group) softmax(col.template segment<Group>(g));
      }
    }
  }
  /// One column of compile-time size, in place.
  template <typename Col>
  static void forward_column(Col& a) noexcept {
    if constexpr (in_registers<typename Col::Scalar>()) {
      softmax_in_registers(a.data(), Col::RowsAtCompileTime);
    } else {
      for (Index g = 0; g < Col::RowsAtCompileTime; g += Group) softmax(a.template segment<Group>(g));
    }
  }

  /// d ← y ⊙ (d - Σ_group y ⊙ d), the softmax Jacobian-vector product per group.
  template <typename In, typename Out, typename D>
  static void backward(const In& /*in*/, const Out& out, D&& d) noexcept {
    using S = typename std::decay_t<D>::Scalar;
    for (Index j = 0; j < d.cols(); ++j) {
      if constexpr (in_registers<S>()) {
        BMPC_ASSERT(out.innerStride() == 1 && d.innerStride() == 1 && d.rows() % Group == 0,
                    "SimNorm: contiguous columns of whole groups");
        backward_in_registers(out.col(j).data(), d.col(j).data(), d.rows());
        continue;
      }
      for (Index g = 0; g < d.rows(); g += Group) {
        const auto y = out.col(j).template segment<Group>(g).array();
        auto dg = d.col(j).template segment<Group>(g).array();
        const auto dot = (y * dg).sum();
        dg = y * (dg - dot);
      }
    }
  }

 private:
  template <typename Seg>
  static void softmax(Seg&& seg) noexcept {
    const auto m = seg.maxCoeff();
    seg = (seg - m).exp();
    seg /= seg.sum();
  }

  // Groups of 8 floats in AVX registers, two to an AVX-512 one (where Eigen vectorises
  // with them, for its exponential): each group's max and sum
  // come from three shuffles inside the register, already broadcast over the group, in
  // place of two reductions to a scalar per group (3x faster at 32 features, measured
  // in docs/performance.md). The arithmetic is the portable path's; sums are added in
  // another order. Other sizes, double and other instruction sets take the portable path.
  template <typename S>
  static constexpr bool in_registers() {
#if defined(EIGEN_VECTORIZE_AVX2)
    return Group == 8 && std::is_same_v<S, float>;
#else
    return false;
#endif
  }

#if defined(EIGEN_VECTORIZE_AVX2)
  // Each group's max and sum, broadcast over it, for the one group of a 256-bit register.
  static __m256 group_max(__m256 v) noexcept {
    v = _mm256_max_ps(v, _mm256_permute_ps(v, 0xB1));  // neighbours swapped
    v = _mm256_max_ps(v, _mm256_permute_ps(v, 0x4E));  // pairs swapped
    return _mm256_max_ps(v, _mm256_permute2f128_ps(v, v, 0x01));  // halves swapped
  }
  static __m256 group_sum(__m256 v) noexcept {
    v = _mm256_add_ps(v, _mm256_permute_ps(v, 0xB1));
    v = _mm256_add_ps(v, _mm256_permute_ps(v, 0x4E));
    return _mm256_add_ps(v, _mm256_permute2f128_ps(v, v, 0x01));
  }
#if defined(EIGEN_VECTORIZE_AVX512)
  // The same for the two groups of a 512-bit register.
  static __m512 group_max(__m512 v) noexcept {
    v = _mm512_max_ps(v, _mm512_permute_ps(v, 0xB1));
    v = _mm512_max_ps(v, _mm512_permute_ps(v, 0x4E));
    return _mm512_max_ps(v, _mm512_shuffle_f32x4(v, v, 0xB1));  // 128-bit quarters swapped in each half
  }
  static __m512 group_sum(__m512 v) noexcept {
    v = _mm512_add_ps(v, _mm512_permute_ps(v, 0xB1));
    v = _mm512_add_ps(v, _mm512_permute_ps(v, 0x4E));
    return _mm512_add_ps(v, _mm512_shuffle_f32x4(v, v, 0xB1));
  }
#endif

  // Softmax of each group of the n values at p (n a multiple of 8).
  static void softmax_in_registers(float* p, Index n) noexcept {
    Index i = 0;
#if defined(EIGEN_VECTORIZE_AVX512)
    for (; i + 16 <= n; i += 16) {
      const __m512 v = _mm512_loadu_ps(p + i);
      const __m512 e = Eigen::internal::pexp(_mm512_sub_ps(v, group_max(v)));
      _mm512_storeu_ps(p + i, _mm512_div_ps(e, group_sum(e)));
    }
#endif
    for (; i < n; i += 8) {
      const __m256 v = _mm256_loadu_ps(p + i);
      const __m256 e = Eigen::internal::pexp(_mm256_sub_ps(v, group_max(v)));
      _mm256_storeu_ps(p + i, _mm256_div_ps(e, group_sum(e)));
    }
  }

  // d ← y ⊙ (d - Σ_group y ⊙ d) for the n values at y and d.
  static void backward_in_registers(const float* y, float* d, Index n) noexcept {
    Index i = 0;
#if defined(EIGEN_VECTORIZE_AVX512)
    for (; i + 16 <= n; i += 16) {
      const __m512 yv = _mm512_loadu_ps(y + i);
      const __m512 dv = _mm512_loadu_ps(d + i);
      _mm512_storeu_ps(d + i, _mm512_mul_ps(yv, _mm512_sub_ps(dv, group_sum(_mm512_mul_ps(yv, dv)))));
    }
#endif
    for (; i < n; i += 8) {
      const __m256 yv = _mm256_loadu_ps(y + i);
      const __m256 dv = _mm256_loadu_ps(d + i);
      _mm256_storeu_ps(d + i, _mm256_mul_ps(yv, _mm256_sub_ps(dv, group_sum(_mm256_mul_ps(yv, dv)))));
    }
  }
#endif
};

/// \brief A parameter-free layer applying `Act` to `Width` features.
/// \tparam Act   Identity, Mish or SimNorm<G>
/// \tparam Width features in and out
template <typename Act, int Width>
class Activation {
  static_assert(Width > 0, "bmpc::nn::Activation: the width must be positive");
  static_assert(Act::template check_width<Width>());

 public:
  static constexpr int in_dim = Width;     ///< input features
  static constexpr int out_dim = Width;    ///< output features
  static constexpr Index param_count = 0;  ///< no parameters

  /// Visits nothing: the layer has no tensors.
  template <typename F>
  static void for_each_tensor(F&& /*f*/) {}

  /// \brief Empty: backward needs only the layer's input and output.
  /// \tparam S scalar type
  template <typename S>
  struct Tape {};

  /// Does nothing: no parameters.
  template <typename S>
  void init(S* /*params*/, Rng& /*rng*/, bool /*is_last*/, const InitOptions& /*options*/) const {}

  /// y = act(x); the parameters and the product-engine argument are ignored.
  template <typename S, typename Unused = std::nullptr_t>
  void forward(const S* /*params*/, ConstBatchRef<S, Width> x, BatchRef<S, Width> y,
               Unused /*gemm*/ = nullptr) const noexcept {
    y = x;
    Act::forward(y);
  }

  /// Same as forward: nothing to record, no randomness.
  template <typename S>
  void forward_train(const S* params, ConstBatchRef<S, Width> x, BatchRef<S, Width> y,
                     Tape<S>& /*tape*/, Rng& /*rng*/, TrainingProducts<S>* /*products*/ = nullptr) const {
    forward(params, x, y);
  }

  /// d_in = act'(x) ⊙ dy; `dx` may be nullptr when the input gradient is not needed.
  template <typename S>
  void backward(const S* /*params*/, ConstBatchRef<S, Width> x, ConstBatchRef<S, Width> y,
                Tape<S>& /*tape*/, ConstBatchRef<S, Width> dy, S* /*grads*/,
                BatchRef<S, Width>* dx, TrainingProducts<S>* /*products*/ = nullptr) const {
    if (dx == nullptr) return;
    *dx = dy;
    Act::backward(x, y, *dx);
  }
};

/// A Mish layer of `Width` features.
template <int Width>
using MishLayer = Activation<Mish, Width>;
/// A SimNorm layer of `Width` features in groups of `Group`.
template <int Width, int Group = 8>
using SimNormLayer = Activation<SimNorm<Group>, Width>;

}  // namespace bmpc::nn
