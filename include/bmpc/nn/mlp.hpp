#pragma once
/// \file
/// \brief `Mlp<S, Layers...>`: layers composed in sequence, with one flat parameter
/// arena, an allocation-free inference forward, and a training forward/backward.

#include <Eigen/Core>
#include <array>
#include <cstddef>
#include <cstring>
#include <string>
#include <tuple>
#include <type_traits>
#include <utility>
#include <vector>

#include "bmpc/core/macros.hpp"
#include "bmpc/math/random.hpp"
#include "bmpc/nn/bf16.hpp"
#include "bmpc/nn/gemm.hpp"
#include "bmpc/nn/init.hpp"
#include "bmpc/nn/tensor.hpp"

namespace bmpc::nn {

namespace detail {

/// Instantiated for each pair of adjacent layers; fires when their widths differ.
template <typename Layer, typename Next>
struct WidthsChain {
  static_assert(Layer::out_dim == Next::in_dim,
                "bmpc::nn::Mlp: consecutive layers do not chain: a layer's out_dim must "
                "equal the next layer's in_dim (see the two layer types below)");
  static constexpr bool value = true;  ///< true; the static_assert fires first when widths differ
};

/// True when each pair of adjacent layers in `Tuple` chains; fails to compile otherwise.
template <typename Tuple, std::size_t... I>
constexpr bool widths_chain(std::index_sequence<I...>) {
  return (WidthsChain<std::tuple_element_t<I, Tuple>, std::tuple_element_t<I + 1, Tuple>>::value &&
          ... && true);
}

}  // namespace detail

/// \brief A multi-layer network with compile-time widths.
///
/// The parameters of all layers live in one flat arena of `param_count` scalars
/// (layer i at `offsets[i]`); gradients, Adam moments and Polyak targets use the same
/// layout. Batches are features × samples.
/// \tparam S      scalar type (float, or double for gradient checks)
/// \tparam Layers the layers, e.g. NormedLinear<16, 12>, Linear<12, 101>; each layer's
///                out_dim must equal the next one's in_dim
template <typename S, typename... Layers>
class Mlp {
  static_assert(sizeof...(Layers) > 0, "bmpc::nn::Mlp: a network needs at least one layer");
  using LayerTuple = std::tuple<Layers...>;
  static_assert(detail::widths_chain<LayerTuple>(
      std::make_index_sequence<sizeof...(Layers) - 1>{}));

 public:
  /// The scalar type S.
  using Scalar = S;
  /// Number of layers.
  static constexpr std::size_t num_layers = sizeof...(Layers);
  /// The type of layer I.
  template <std::size_t I>
  using LayerAt = std::tuple_element_t<I, LayerTuple>;

  /// widths[0] is the input width, widths[i + 1] the output width of layer i.
  static constexpr std::array<int, num_layers + 1> widths{LayerAt<0>::in_dim,
                                                          Layers::out_dim...};
  static constexpr int in_dim = widths.front();  ///< input features of the first layer
  static constexpr int out_dim = widths.back();  ///< output features of the last layer

  /// offsets[i]: where layer i's parameters start in the arena.
  static constexpr std::array<Index, num_layers> offsets = [] {
    std::array<Index, num_layers> out{};
    const std::array<Index, num_layers> counts{Layers::param_count...};
    Index at = 0;
    for (std::size_t i = 0; i < num_layers; ++i) {
      out[i] = at;
      at += counts[i];
    }
    return out;
  }();
  /// Scalars of all layers' parameters: the arena size.
  static constexpr Index param_count = (Index{0} + ... + Layers::param_count);

  /// The widest input or output of any layer: sizes the product buffers.
  static constexpr int max_width = [] {
    int w = 0;
    for (int x : widths) w = x > w ? x : w;
    return w;
  }();

  /// The widest hidden activation (0 for a single layer): sizes the inference scratch.
  static constexpr int max_hidden_width = [] {
    int w = 0;
    for (std::size_t i = 1; i < num_layers; ++i) w = widths[i] > w ? widths[i] : w;
    return w;
  }();

 private:
  template <std::size_t... I>
  static auto acts_type(std::index_sequence<I...>) -> std::tuple<Batch<S, widths[I]>...>;

 public:
  /// Scratch for the inference forward, sized once for at most `capacity` samples.
  struct Workspace {
    /// \var ping
    /// \brief outputs of layers 0, 2, 4, … but the last (max_hidden_width · capacity scalars)
    /// \var pong
    /// \brief outputs of layers 1, 3, 5, … but the last (same size)
    Arena<S> ping, pong;
    Gemm<S> gemm;  ///< packing buffers for the largest product of this network
    Bf16Product bf16;  ///< the bf16 products' scratch (reserved for Precision::bf16 only)
    Index capacity = 0;  ///< the most samples one forward may take
  };

  /// Each layer's W in bf16 (empty for a layer without one): what a bf16 forward reads.
  using Bf16Layers = std::array<Bf16Weights, num_layers>;

  /// What a training forward keeps for backward: every activation and each layer's tape.
  struct Tape {
    /// Activations: acts[0] the input, acts[i + 1] the output of layer i.
    decltype(acts_type(std::make_index_sequence<num_layers + 1>{})) acts;
    /// Backward scratch: grads[i] = dL/d acts[i] for 0 < i < num_layers.
    decltype(acts_type(std::make_index_sequence<num_layers + 1>{})) grads;
    std::tuple<typename Layers::template Tape<S>...> layers;  ///< each layer's own tape
    TrainingProducts<S> products;  ///< the products' kernels and scratch

    /// The output of the last training forward.
    const Batch<S, out_dim>& output() const { return std::get<num_layers>(acts); }
    /// The input of the last training forward.
    const Batch<S, in_dim>& input() const { return std::get<0>(acts); }
  };

  Mlp() = default;

  /// Layer I (e.g. to set its dropout).
  template <std::size_t I>
  LayerAt<I>& layer() noexcept { return std::get<I>(layers_); }
  /// Layer I.
  template <std::size_t I>
  const LayerAt<I>& layer() const noexcept { return std::get<I>(layers_); }

  /// Visits every parameter tensor: f(const TensorInfo&), names "layer<i>.<tensor>".
  template <typename F>
  static void for_each_tensor(F&& f) {
    visit_tensors(f, std::make_index_sequence<num_layers>{});
  }

  /// Every parameter tensor, in arena order (see for_each_tensor).
  static std::vector<TensorInfo> tensors() {
    std::vector<TensorInfo> out;
    for_each_tensor([&](const TensorInfo& t) { out.push_back(t); });
    return out;
  }

  /// A zero-filled arena for this network's parameters (or gradients).
  static Arena<S> make_arena() { return Arena<S>::Zero(param_count); }

  /// Initialises `params` (param_count scalars) as `options` says (docs/algorithm.md §1.4 by default).
  void init(S* params, Rng& rng, const InitOptions& options = {}) const {
    options.validate();
    init_layers(params, rng, options, std::make_index_sequence<num_layers>{});
  }

  /// A workspace for inference forwards of up to `capacity` samples (allocates); with
  /// Precision::bf16 also for bf16 forwards.
  Workspace make_workspace(Index capacity, Precision precision = Precision::fp32) const {
    Workspace ws;
    ws.capacity = capacity;
    ws.ping.resize(Index{max_hidden_width} * capacity);
    ws.pong.resize(Index{max_hidden_width} * capacity);
    ws.gemm.reserve(max_width, capacity, max_width);
    for (std::size_t i = 0; i < num_layers; ++i) ws.gemm.prepare(widths[i + 1], widths[i]);
    if (precision == Precision::bf16) {
      ws.bf16.reserve(max_width, max_width, capacity);
      for (std::size_t i = 0; i < num_layers; ++i) ws.bf16.prepare(widths[i + 1], widths[i]);
    }
    return ws;
  }

  /// Converts every layer's W in `params` to bf16 for `kernel` (by default the one
  /// choose_bf16_kernel() picks here) into `out`, allocating when `out` is first filled:
  /// once after the weights change, before bf16 forwards read them.
  static void to_bf16(const S* params, Bf16Layers& out, Bf16Kernel kernel = choose_bf16_kernel()) {
    static_assert(std::is_same_v<S, float>, "bmpc::nn::Mlp::to_bf16: bf16 forwards are for float networks");
    to_bf16_layers(params, out, kernel, std::make_index_sequence<num_layers>{});
  }

  /// Inference forward (no dropout, keeps nothing, allocates nothing):
  /// y = net(x) for x.cols() ≤ ws.capacity samples.
  /// With `bf16` (to_bf16 of `params`) and a workspace made for Precision::bf16, every
  /// product is a bf16 one (with a workspace made without, fp32 ones).
  BMPC_NONBLOCKING void forward(const S* params, ConstBatchRef<S, in_dim> x,
                                BatchRef<S, out_dim> y, Workspace& ws,
                                const Bf16Layers* bf16 = nullptr) const noexcept {
    BMPC_ASSERT(x.cols() <= ws.capacity, "Mlp::forward: batch larger than the workspace");
    BMPC_ASSERT(y.cols() == x.cols(), "Mlp::forward: output and input batch sizes differ");
    forward_from<0>(params, x, y, ws, bf16);
  }

  /// Inference forward that allocates its result and scratch (convenience).
  Batch<S, out_dim> forward(const S* params, ConstBatchRef<S, in_dim> x) const {
    Batch<S, out_dim> y(out_dim, x.cols());
    Workspace ws = make_workspace(x.cols());
    forward(params, x, y, ws);
    return y;
  }

  /// Training forward: keeps every activation in `tape` (dropout active, drawn from rng).
  const Batch<S, out_dim>& forward_train(const S* params, ConstBatchRef<S, in_dim> x,
                                         Tape& tape, Rng& rng) const {
    std::get<0>(tape.acts) = x;
    train_from<0>(params, tape, rng);
    return tape.output();
  }

  /// Backward of the last training forward: accumulates dL/dθ into `grads`
  /// (param_count scalars) and writes dL/dx into `dx`.
  void backward(const S* params, Tape& tape, ConstBatchRef<S, out_dim> dy, S* grads,
                BatchRef<S, in_dim> dx) const {
    backward_from<num_layers - 1>(params, tape, dy, grads, &dx);
  }

  /// Backward without the input gradient (saves the first layer's Wᵀ dy).
  void backward(const S* params, Tape& tape, ConstBatchRef<S, out_dim> dy, S* grads) const {
    backward_from<num_layers - 1>(params, tape, dy, grads, nullptr);
  }

 private:
  template <typename F, std::size_t... I>
  static void visit_tensors(F& f, std::index_sequence<I...>) {
    (LayerAt<I>::for_each_tensor([&](const char* name, Index offset, Index rows, Index cols) {
       f(TensorInfo{"layer" + std::to_string(I) + "." + name, offsets[I] + offset, rows, cols});
     }),
     ...);
  }

  template <std::size_t... I>
  void init_layers(S* params, Rng& rng, const InitOptions& options,
                   std::index_sequence<I...>) const {
    (std::get<I>(layers_).init(params + offsets[I], rng, I + 1 == num_layers, options), ...);
  }

  template <std::size_t I, typename X>
  void forward_from(const S* params, const X& x, BatchRef<S, out_dim>& y, Workspace& ws,
                    const Bf16Layers* bf16) const noexcept {
    if constexpr (I + 1 == num_layers) {
      layer_forward<I>(params, x, y, ws, bf16);
    } else {
      constexpr int width = widths[I + 1];
      S* buffer = (I % 2 == 0 ? ws.ping : ws.pong).data();
      Eigen::Map<Batch<S, width>> out(buffer, width, x.cols());
      layer_forward<I>(params, x, out, ws, bf16);
      forward_from<I + 1>(params, out, y, ws, bf16);
    }
  }

  // Layer I's inference forward, its product on the workspace's Gemm or in bf16.
  template <std::size_t I, typename X, typename Y>
  void layer_forward(const S* params, const X& x, Y& y, Workspace& ws, const Bf16Layers* bf16) const noexcept {
    if constexpr (std::is_same_v<S, float>) {
      // A workspace made without Precision::bf16 has no scratch for it: fp32.
      if (bf16 != nullptr && !(*bf16)[I].empty() && ws.bf16.fits(widths[I], x.cols())) {
        Bf16LayerProduct product{&ws.bf16, &(*bf16)[I]};
        std::get<I>(layers_).template forward<S>(params + offsets[I], x, y, &product);
        return;
      }
    }
    std::get<I>(layers_).template forward<S>(params + offsets[I], x, y, &ws.gemm);
  }

  template <std::size_t... I>
  static void to_bf16_layers(const S* params, Bf16Layers& out, Bf16Kernel kernel, std::index_sequence<I...>) {
    (LayerAt<I>::for_each_tensor([&](const char* name, Index offset, Index rows, Index cols) {
       if (std::strcmp(name, "linear.weight") == 0) out[I].assign(params + offsets[I] + offset, rows, cols, kernel);
     }),
     ...);
  }

  template <std::size_t I>
  void train_from(const S* params, Tape& tape, Rng& rng) const {
    const auto& in = std::get<I>(tape.acts);
    auto& out = std::get<I + 1>(tape.acts);
    out.resize(widths[I + 1], in.cols());
    std::get<I>(layers_).template forward_train<S>(params + offsets[I], in, out,
                                                   std::get<I>(tape.layers), rng, &tape.products);
    if constexpr (I + 1 < num_layers) train_from<I + 1>(params, tape, rng);
  }

  template <std::size_t I>
  void backward_from(const S* params, Tape& tape, ConstBatchRef<S, widths[I + 1]> dy,
                     S* grads, BatchRef<S, in_dim>* dx) const {
    const auto& layer = std::get<I>(layers_);
    if constexpr (I == 0) {
      layer.template backward<S>(params + offsets[0], std::get<0>(tape.acts),
                                 std::get<1>(tape.acts), std::get<0>(tape.layers), dy,
                                 grads + offsets[0], dx, &tape.products);
    } else {
      auto& d_in = std::get<I>(tape.grads);
      d_in.resize(widths[I], dy.cols());
      BatchRef<S, widths[I]> d_in_ref(d_in);
      layer.template backward<S>(params + offsets[I], std::get<I>(tape.acts),
                                 std::get<I + 1>(tape.acts), std::get<I>(tape.layers), dy,
                                 grads + offsets[I], &d_in_ref, &tape.products);
      backward_from<I - 1>(params, tape, d_in, grads, dx);
    }
  }

  LayerTuple layers_;
};

}  // namespace bmpc::nn
