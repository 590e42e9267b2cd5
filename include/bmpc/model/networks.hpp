#pragma once
/// \file
/// \brief The networks of docs/algorithm.md §1.2 (and the termination head of §8), as
/// Mlp types built from a Dims.

#include <utility>

#include "bmpc/core/dims.hpp"
#include "bmpc/nn/activation.hpp"
#include "bmpc/nn/linear.hpp"
#include "bmpc/nn/mlp.hpp"
#include "bmpc/nn/normed_linear.hpp"

namespace bmpc {

namespace detail {

template <std::size_t, int Value>
inline constexpr int repeat_width = Value;

template <typename S, Dims D, typename Hidden>
struct EncoderOf;

template <typename S, Dims D, std::size_t... I>
struct EncoderOf<S, D, std::index_sequence<I...>> {
  using type = nn::Mlp<S, nn::NormedLinear<D.obs, D.enc>,
                       nn::NormedLinear<repeat_width<I, D.enc>, D.enc>...,
                       nn::NormedLinear<D.enc, D.latent, nn::SimNorm<D.simnorm_group>>>;
};

}  // namespace detail

/// \brief The network types of one agent.
/// \tparam D the agent's sizes
/// \tparam S the scalar type
template <Dims D, typename S = float>
struct Networks {
  static_assert(check_dims<D>());

  /// obs → (enc)^(max(num_enc_layers - 1, 1)) → latent (SimNorm).
  using Encoder =
      typename detail::EncoderOf<S, D,
                                 std::make_index_sequence<D.encoder_hidden_layers() - 1>>::type;
  /// [z, a] → mlp → mlp → latent (SimNorm).
  using Dynamics = nn::Mlp<S, nn::NormedLinear<D.latent + D.action, D.mlp>,
                           nn::NormedLinear<D.mlp, D.mlp>,
                           nn::NormedLinear<D.mlp, D.latent, nn::SimNorm<D.simnorm_group>>>;
  /// [z, a] → mlp → mlp → num_bins reward logits.
  using Reward = nn::Mlp<S, nn::NormedLinear<D.latent + D.action, D.mlp>,
                         nn::NormedLinear<D.mlp, D.mlp>, nn::Linear<D.mlp, D.num_bins>>;
  /// z (V) or [z, a] (Q) → mlp (dropout) → mlp → num_bins value logits; one per ensemble member.
  using Value = nn::Mlp<S, nn::NormedLinear<D.value_input_dim(), D.mlp>, nn::NormedLinear<D.mlp, D.mlp>,
                        nn::Linear<D.mlp, D.num_bins>>;
  /// z → mlp → mlp → (μ_raw, s_raw), 2 · action outputs.
  using Policy = nn::Mlp<S, nn::NormedLinear<D.latent, D.mlp>, nn::NormedLinear<D.mlp, D.mlp>,
                         nn::Linear<D.mlp, 2 * D.action>>;
  /// z → mlp → mlp → 1 termination logit (episodic tasks, docs/algorithm.md §8).
  using Termination = nn::Mlp<S, nn::NormedLinear<D.latent, D.mlp>, nn::NormedLinear<D.mlp, D.mlp>,
                              nn::Linear<D.mlp, 1>>;
};

}  // namespace bmpc
