#pragma once
/// \file
/// \brief `LayerNorm<Width>` over the features of each sample, as PyTorch's
/// nn.LayerNorm: biased variance, eps inside the square root, learnable gain and bias.

#include <Eigen/Core>
#include <algorithm>
#include <cmath>
#include <cstddef>

#include "bmpc/core/macros.hpp"
#include "bmpc/math/random.hpp"
#include "bmpc/nn/gemm.hpp"
#include "bmpc/nn/init.hpp"
#include "bmpc/nn/tensor.hpp"

namespace bmpc::nn {

/// The default step after LayerNorm::normalize's columns: nothing.
struct NoColumnStep {
  /// Does nothing.
  template <typename Col>
  void operator()(Col& /*column*/, Index /*j*/) const noexcept {}
};

/// \brief Layer normalisation: y = g ⊙ (x - mean) / sqrt(var + eps) + b per column.
///
/// Parameters in the arena: `ln.weight` (the gain g, Width), then `ln.bias` (Width).
/// \tparam Width features per sample
template <int Width>
class LayerNorm {
  static_assert(Width > 0, "bmpc::nn::LayerNorm<Width>: the width must be positive");

 public:
  static constexpr int in_dim = Width;                    ///< input features
  static constexpr int out_dim = Width;                   ///< output features
  static constexpr Index param_count = 2 * Index{Width};  ///< gain and bias, Width each

  double eps = 1e-5;  ///< added to the variance, as PyTorch's default

  /// Calls f(name, offset, rows, cols) for `ln.weight` and `ln.bias` (Width × 1 each).
  template <typename F>
  static void for_each_tensor(F&& f) {
    f("ln.weight", Index{0}, Index{Width}, Index{1});
    f("ln.bias", Index{Width}, Index{Width}, Index{1});
  }

  /// \brief What backward needs: the normalised input and 1 / sqrt(var + eps) per sample.
  /// \tparam S scalar type
  template <typename S>
  struct Tape {
    Batch<S, Width> xhat;                      ///< normalised input, Width × n
    Eigen::Matrix<S, 1, Eigen::Dynamic> rstd;  ///< 1 / sqrt(var + eps), 1 × n
  };

  /// Sets the gain to 1 and the bias to 0.
  template <typename S>
  void init(S* params, Rng& /*rng*/, bool /*is_last*/, const InitOptions& /*options*/) const {
    for (Index i = 0; i < Width; ++i) {
      params[i] = S(1);
      params[Width + i] = S(0);
    }
  }

  /// Normalises `y` in place, `input_bias` (Width values, or nullptr) added to each
  /// column first: the bias of the Linear before it, folded into this pass. With a
  /// tape, keeps what backward needs. `then(column, j)` runs on each normalised column
  /// while it is in the cache (the layer's activation).
  template <typename S, typename Y, typename Then = NoColumnStep>
  void normalize(const S* params, const S* input_bias, Y& y, Tape<S>* tape, Then&& then = {}) const noexcept {
    const Eigen::Map<const Eigen::Array<S, Width, 1>> gain(params);
    const Eigen::Map<const Eigen::Array<S, Width, 1>> bias(params + Width);
    const S eps_s = static_cast<S>(eps);
    BMPC_ASSERT(y.rows() == Width && y.innerStride() == 1, "LayerNorm::normalize: columns of Width contiguous values");
    // A column's normalisation is a chain of dependent steps (two sums, a square root),
    // and its activation waits for it. Column by column, the core cannot reach the next
    // column's chain past the activation; normalising a block of columns before their
    // activations lets the chains overlap (twice as fast at 64 wide, docs/performance.md).
    for (Index j0 = 0; j0 < y.cols(); j0 += kBlock) {
      const Index j1 = std::min(y.cols(), j0 + kBlock);
      for (Index j = j0; j < j1; ++j) {
        // A column of fixed size: unrolled reductions, no run-time loop bounds.
        Eigen::Map<Eigen::Array<S, Width, 1>> col(y.col(j).data());
        S mean;
        if (input_bias != nullptr) {  // as many passes over the column as without it
          const Eigen::Map<const Eigen::Array<S, Width, 1>> shift(input_bias);
          mean = (col + shift).mean();
          col = col + shift - mean;
        } else {
          mean = col.mean();
          col -= mean;
        }
        const S rstd = S(1) / std::sqrt(col.square().mean() + eps_s);
        col *= rstd;
        if (tape != nullptr) {
          tape->xhat.col(j) = col.matrix();
          tape->rstd(j) = rstd;
        }
        col = col * gain + bias;
      }
      for (Index j = j0; j < j1; ++j) {
        Eigen::Map<Eigen::Array<S, Width, 1>> col(y.col(j).data());
        then(col, j);
      }
    }
  }

  /// Backpropagates `d` in place (from dL/dy to dL/dx), accumulating dg and db.
  template <typename S, typename D>
  void backpropagate(const S* params, const Tape<S>& tape, D& d, S* grads) const noexcept {
    const Eigen::Map<const DynamicVector<S>> gain(params, Width);
    Eigen::Map<DynamicVector<S>> dgain(grads, Width);
    Eigen::Map<DynamicVector<S>> dbias(grads + Width, Width);
    for (Index j = 0; j < d.cols(); ++j) {
      auto dj = d.col(j).array();
      const auto xhat = tape.xhat.col(j).array();
      dgain.array() += dj * xhat;
      dbias.array() += dj;
      dj *= gain.array();  // now dL/dxhat
      const S mean_d = dj.mean();
      const S mean_dx = (dj * xhat).mean();
      dj = tape.rstd(j) * (dj - mean_d - xhat * mean_dx);
    }
  }

  /// y = LayerNorm(x); the product-engine argument is ignored.
  template <typename S, typename Unused = std::nullptr_t>
  void forward(const S* params, ConstBatchRef<S, Width> x, BatchRef<S, Width> y,
               Unused /*gemm*/ = nullptr) const noexcept {
    y = x;
    normalize<S>(params, nullptr, y, nullptr);
  }

  /// y = LayerNorm(x), keeping in `tape` what backward needs.
  template <typename S>
  void forward_train(const S* params, ConstBatchRef<S, Width> x, BatchRef<S, Width> y,
                     Tape<S>& tape, Rng& /*rng*/, TrainingProducts<S>* /*products*/ = nullptr) const {
    tape.xhat.resize(Width, x.cols());
    tape.rstd.resize(1, x.cols());
    y = x;
    normalize<S>(params, nullptr, y, &tape);
  }

  /// Backward of forward_train: dg and db accumulated into `grads`, dL/dx into `*dx` if set.
  template <typename S>
  void backward(const S* params, ConstBatchRef<S, Width> /*x*/, ConstBatchRef<S, Width> /*y*/,
                Tape<S>& tape, ConstBatchRef<S, Width> dy, S* grads,
                BatchRef<S, Width>* dx, TrainingProducts<S>* /*products*/ = nullptr) const {
    if (dx != nullptr) {
      *dx = dy;
      backpropagate<S>(params, tape, *dx, grads);
    } else {
      Batch<S, Width> d = dy;
      backpropagate<S>(params, tape, d, grads);
    }
  }

 private:
  // Columns normalised before the activation runs on them (normalize).
  static constexpr Index kBlock = 8;
};

}  // namespace bmpc::nn
