#pragma once
/// \file
/// \brief `Linear<In, Out>`: y = W x + b on a batch (features × samples).

#include <Eigen/Core>

#include "bmpc/math/random.hpp"
#include "bmpc/nn/gemm.hpp"
#include "bmpc/nn/init.hpp"
#include "bmpc/nn/tensor.hpp"

namespace bmpc::nn {

/// \brief A fully connected layer, y = W x + b.
///
/// Parameters in the arena: `linear.weight` (Out × In, column-major), then
/// `linear.bias` (Out).
/// \tparam In  input features
/// \tparam Out output features
template <int In, int Out>
class Linear {
  static_assert(In > 0 && Out > 0, "bmpc::nn::Linear<In, Out>: widths must be positive");

 public:
  static constexpr int in_dim = In;                         ///< input features
  static constexpr int out_dim = Out;                       ///< output features
  static constexpr Index weight_count = Index{In} * Out;    ///< weight scalars, Out · In
  static constexpr Index param_count = weight_count + Out;  ///< weight and bias scalars

  /// Calls f(name, offset, rows, cols) for `linear.weight` (Out × In) and `linear.bias`.
  template <typename F>
  static void for_each_tensor(F&& f) {
    f("linear.weight", Index{0}, Index{Out}, Index{In});
    f("linear.bias", weight_count, Index{Out}, Index{1});
  }

  /// \brief Empty: backward needs only the layer's input.
  /// \tparam S scalar type
  template <typename S>
  struct Tape {};

  /// The weight W as an Out × In map of `params` (run-time sized, see DynamicMatrix).
  template <typename S>
  static auto weight(const S* params) {
    return Eigen::Map<const DynamicMatrix<S>>(params, Out, In);
  }
  /// The bias b as an Out × 1 map of `params + weight_count`.
  template <typename S>
  static auto bias(const S* params) {
    return Eigen::Map<const DynamicVector<S>>(params + weight_count, Out);
  }

  /// Initialises W and b with init_linear; `is_last`: the network's last layer.
  template <typename S>
  void init(S* params, Rng& rng, bool is_last, const InitOptions& options) const {
    init_linear(params, params + weight_count, In, Out, rng, is_last, options);
  }

  /// y = W x + b.
  template <typename S, typename Product = Gemm<S>>
  void forward(const S* params, ConstBatchRef<S, In> x, BatchRef<S, Out> y,
               Product* product = nullptr) const noexcept {
    multiply(params, x, y, product);
    y.colwise() += bias(params);
  }

  /// Same as forward, W x on `products` when given: nothing to record, no randomness.
  template <typename S>
  void forward_train(const S* params, ConstBatchRef<S, In> x, BatchRef<S, Out> y,
                     Tape<S>& /*tape*/, Rng& /*rng*/, TrainingProducts<S>* products = nullptr) const {
    train_product(params, x, y, products);
    y.colwise() += bias(params);
  }

  /// y = W x without the bias (NormedLinear adds it in its LayerNorm pass): by `product`
  /// (a reserved Gemm, which allocates nothing, or a Bf16LayerProduct), or by Eigen
  /// without one.
  template <typename S, typename Product = Gemm<S>>
  static void multiply(const S* params, ConstBatchRef<S, In> x, BatchRef<S, Out> y, Product* product) noexcept {
    if (product != nullptr) {
      product->multiply(weight(params), x, y);
    } else {
      y.noalias() = weight(params) * x;
    }
  }

  /// multiply on `products`' Gemm, its kernel for this shape made here on first use (or
  /// by Eigen without it): a training forward's product.
  template <typename S>
  static void train_product(const S* params, ConstBatchRef<S, In> x, BatchRef<S, Out> y,
                            TrainingProducts<S>* products) {
    Gemm<S>* gemm = products != nullptr ? &products->gemm : nullptr;
    if (gemm != nullptr) gemm->prepare(Out, In);
    multiply(params, x, y, gemm);
  }

  /// Accumulates dW += dy xᵀ and db += Σ_columns dy into `grads`; writes dx = Wᵀ dy
  /// unless `dx` is nullptr.
  template <typename S>
  void backward(const S* params, ConstBatchRef<S, In> x, ConstBatchRef<S, Out> /*y*/,
                Tape<S>& /*tape*/, ConstBatchRef<S, Out> dy, S* grads,
                BatchRef<S, In>* dx, TrainingProducts<S>* products = nullptr) const {
    accumulate(params, x, dy, grads, dx, products);
  }

  /// The shared backward of Linear and NormedLinear, given the gradient at W x + b;
  /// with `products`, dW += d xᵀ (x read transposed by the kernel) and dx = (Wᵀ) d on
  /// its Gemm, Wᵀ copied into its scratch (a copy costs 1/n of the product).
  template <typename S>
  static void accumulate(const S* params, ConstBatchRef<S, In> x, ConstBatchRef<S, Out> d,
                         S* grads, BatchRef<S, In>* dx, TrainingProducts<S>* products = nullptr) {
    Eigen::Map<DynamicMatrix<S>> dw(grads, Out, In);
    Eigen::Map<DynamicVector<S>> db(grads + weight_count, Out);
    db += d.rowwise().sum();
    const Index n = d.cols();
    if (products == nullptr || n < Gemm<S>::kPanel) {
      dw.noalias() += d * x.transpose();
      if (dx != nullptr) dx->noalias() = weight(params).transpose() * d;
      return;
    }
    Gemm<S>& gemm = products->gemm;
    gemm.prepare_transposed(Out, n, In);
    gemm.multiply_add_transposed(d, x, dw);
    if (dx != nullptr) {
      auto w_t = products->scratch(In, Out);
      transpose_into(weight(params), w_t);
      gemm.prepare(In, Out);
      gemm.multiply(w_t, d, *dx);
    }
  }
};

}  // namespace bmpc::nn
