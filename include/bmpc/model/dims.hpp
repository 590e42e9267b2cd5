#pragma once
/// \file
/// \brief `Dims`: the compile-time sizes of one agent, and the TD-MPC2 presets.

#include <array>

namespace bmpc {

/// \brief Every compile-time size of an agent, as one structural value usable as a
/// template argument: `WorldModel<Dims{.obs = 24, .action = 6, .latent = 128}>`.
/// Defaults are docs/algorithm.md's (§1.2): enc 256, mlp 512, latent 512, 2 encoder layers,
/// 2 value nets, 101 bins, SimNorm groups of 8.
struct Dims {
  int obs = 0;             ///< observation size
  int action = 0;          ///< action size (actions live in [-1, 1])
  int latent = 512;        ///< latent state size (a multiple of simnorm_group)
  int mlp = 512;           ///< hidden width of dynamics, reward, value and policy nets
  int enc = 256;           ///< hidden width of the encoder
  int num_enc_layers = 2;  ///< encoder layers; max(num_enc_layers - 1, 1) are hidden
  int num_q = 2;           ///< value-ensemble size
  int num_bins = 101;      ///< two-hot support points for rewards and values
  int simnorm_group = 8;   ///< SimNorm group size

  /// Hidden encoder layers, max(num_enc_layers - 1, 1).
  constexpr int encoder_hidden_layers() const { return num_enc_layers > 1 ? num_enc_layers - 1 : 1; }

  /// Number of fields, as stored in file headers.
  static constexpr int field_count = 9;
  /// The fields' names in declaration order.
  static constexpr std::array<const char*, field_count> field_names{
      "obs", "action", "latent", "mlp", "enc", "num_enc_layers", "num_q", "num_bins", "simnorm_group"};
  /// The fields' values in declaration order.
  constexpr std::array<int, field_count> fields() const {
    return {obs, action, latent, mlp, enc, num_enc_layers, num_q, num_bins, simnorm_group};
  }

  /// Equal when every field is.
  friend constexpr bool operator==(const Dims&, const Dims&) = default;
};

/// Checks a Dims at compile time, one sentence per rule.
template <Dims D>
constexpr bool check_dims() {
  static_assert(D.obs > 0, "bmpc::Dims: obs must be positive");
  static_assert(D.action > 0, "bmpc::Dims: action must be positive");
  static_assert(D.latent > 0 && D.mlp > 0 && D.enc > 0, "bmpc::Dims: widths must be positive");
  static_assert(D.simnorm_group > 0 && D.latent % D.simnorm_group == 0,
                "bmpc::Dims: latent must be a multiple of simnorm_group");
  static_assert(D.num_enc_layers >= 1, "bmpc::Dims: num_enc_layers must be at least 1");
  static_assert(D.num_q >= 2, "bmpc::Dims: the value ensemble needs at least 2 members");
  static_assert(D.num_bins >= 2, "bmpc::Dims: num_bins must be at least 2");
  return true;
}

/// TD-MPC2's 1M model: enc 256, mlp 384, latent 128.
template <int Obs, int Action>
inline constexpr Dims Preset1M{.obs = Obs, .action = Action, .latent = 128, .mlp = 384, .enc = 256};

/// TD-MPC2's 5M model (the default sizes of docs/algorithm.md §1.2): enc 256, mlp 512, latent 512.
template <int Obs, int Action>
inline constexpr Dims Preset5M{.obs = Obs, .action = Action, .latent = 512, .mlp = 512, .enc = 256};

/// A CPU-friendly size: enc 128, mlp 256, latent 64.
template <int Obs, int Action>
inline constexpr Dims PresetSmall{.obs = Obs, .action = Action, .latent = 64, .mlp = 256, .enc = 128};

}  // namespace bmpc
