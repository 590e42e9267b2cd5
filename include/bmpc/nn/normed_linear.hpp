#pragma once
/// \file
/// \brief `NormedLinear<In, Out, Act>`: Linear → dropout (training only) → LayerNorm →
/// activation, the building block of every network (docs/algorithm.md §1.1).

#include <Eigen/Core>

#include "bmpc/core/error.hpp"
#include "bmpc/math/random.hpp"
#include "bmpc/nn/activation.hpp"
#include "bmpc/nn/init.hpp"
#include "bmpc/nn/layer_norm.hpp"
#include "bmpc/nn/linear.hpp"
#include "bmpc/nn/tensor.hpp"

namespace bmpc::nn {

/// \brief y = act(LayerNorm(dropout(W x + b))).
///
/// Parameters in the arena: `linear.weight`, `linear.bias`, `ln.weight`, `ln.bias`.
/// Dropout is inverted (kept entries scaled by 1 / (1 - p)) and active only in
/// forward_train; its mask comes from the generator passed in.
/// \tparam In  input features
/// \tparam Out output features
/// \tparam Act Mish (default), SimNorm<G> or Identity
template <int In, int Out, typename Act = Mish>
class NormedLinear {
  static_assert(Act::template check_width<Out>());

 public:
  /// The activation type Act.
  using Activation = Act;
  static constexpr int in_dim = In;    ///< input features
  static constexpr int out_dim = Out;  ///< output features

  /// Where the LayerNorm parameters start, after the Linear ones.
  static constexpr Index ln_offset = Linear<In, Out>::param_count;
  /// Linear and LayerNorm parameter scalars.
  static constexpr Index param_count = ln_offset + LayerNorm<Out>::param_count;

  NormedLinear() = default;
  /// With dropout probability `dropout`; throws ConfigError unless it is in [0, 1).
  explicit NormedLinear(double dropout) { set_dropout(dropout); }

  /// Sets the dropout probability p ∈ [0, 1).
  void set_dropout(double p) {
    if (!(p >= 0.0 && p < 1.0)) throw ConfigError("NormedLinear: dropout must be in [0, 1)");
    dropout_ = p;
  }
  /// The dropout probability p.
  double dropout() const noexcept { return dropout_; }

  /// Calls f(name, offset, rows, cols) for the Linear tensors, then the LayerNorm ones.
  template <typename F>
  static void for_each_tensor(F&& f) {
    Linear<In, Out>::for_each_tensor(f);
    LayerNorm<Out>::for_each_tensor(
        [&](const char* name, Index offset, Index rows, Index cols) {
          f(name, ln_offset + offset, rows, cols);
        });
  }

  /// \brief What backward needs of one training forward.
  /// \tparam S scalar type
  template <typename S>
  struct Tape {
    typename LayerNorm<Out>::template Tape<S> ln;  ///< the LayerNorm's tape
    Batch<S, Out> mask;  ///< dropout mask, scaled by 1 / (1 - p); empty without dropout
    Batch<S, Out> slope;  ///< act'(x) at the activation's input, kept only when Act's backward reads it
    Batch<S, Out> d;     ///< backward scratch
  };

  /// Initialises the Linear (`is_last`: the network's last layer) and the LayerNorm.
  template <typename S>
  void init(S* params, Rng& rng, bool is_last, const InitOptions& options) const {
    linear_.init(params, rng, is_last, options);
    norm_.init(params + ln_offset, rng, is_last, options);
  }

  /// Inference forward, without dropout; the product as Linear::multiply's.
  template <typename S, typename Product = Gemm<S>>
  void forward(const S* params, ConstBatchRef<S, In> x, BatchRef<S, Out> y,
               Product* product = nullptr) const noexcept {
    Linear<In, Out>::multiply(params, x, y, product);
    // The Linear's bias added, and the activation run, in the LayerNorm's pass over each
    // column, while it is in the cache.
    norm_.template normalize<S>(params + ln_offset, Linear<In, Out>::bias(params).data(), y, nullptr,
                                [](auto& column, Index) { Act::forward_column(column); });
  }

  /// Training forward: dropout drawn from `rng`, and what backward needs kept in `tape`;
  /// the product on `products` when given (Linear::train_product).
  template <typename S>
  void forward_train(const S* params, ConstBatchRef<S, In> x, BatchRef<S, Out> y,
                     Tape<S>& tape, Rng& rng, TrainingProducts<S>* products = nullptr) const {
    const Index n = x.cols();
    Linear<In, Out>::train_product(params, x, y, products);
    // The bias is added in the LayerNorm's pass, unless dropout needs it first.
    const S* input_bias = Linear<In, Out>::bias(params).data();
    if (dropout_ > 0.0) {
      const S keep_scale = static_cast<S>(1.0 / (1.0 - dropout_));
      tape.mask.resize(Out, n);
      for (Index i = 0; i < tape.mask.size(); ++i) {
        tape.mask.data()[i] = rng.uniform() < dropout_ ? S(0) : keep_scale;
      }
      y.array() = (y.colwise() + Linear<In, Out>::bias(params)).array() * tape.mask.array();
      input_bias = nullptr;
    } else {
      tape.mask.resize(Out, 0);
    }
    tape.ln.xhat.resize(Out, n);
    tape.ln.rstd.resize(1, n);
    if constexpr (Act::needs_input) tape.slope.resize(Out, n);
    norm_.template normalize<S>(params + ln_offset, input_bias, y, &tape.ln, [&](auto& column, Index j) {
      if constexpr (Act::needs_input) {
        Act::forward_column_with_slope(column, tape.slope.col(j).array());
      } else {
        Act::forward_column(column);
      }
    });
  }

  /// Backward of forward_train: dL/dθ accumulated into `grads`, dL/dx into `*dx` if set;
  /// the products on `products` when given (Linear::accumulate).
  template <typename S>
  void backward(const S* params, ConstBatchRef<S, In> x, ConstBatchRef<S, Out> y,
                Tape<S>& tape, ConstBatchRef<S, Out> dy, S* grads,
                BatchRef<S, In>* dx, TrainingProducts<S>* products = nullptr) const {
    if constexpr (Act::needs_input) {
      tape.d = dy.cwiseProduct(tape.slope);  // act'(x) ⊙ dy in one pass
    } else {
      tape.d = dy;
      Act::backward(tape.slope, y, tape.d);
    }
    norm_.template backpropagate<S>(params + ln_offset, tape.ln, tape.d, grads + ln_offset);
    if (tape.mask.cols() != 0) tape.d.array() *= tape.mask.array();
    Linear<In, Out>::template accumulate<S>(params, x, tape.d, grads, dx, products);
  }

 private:
  Linear<In, Out> linear_;
  LayerNorm<Out> norm_;
  double dropout_ = 0.0;
};

}  // namespace bmpc::nn
