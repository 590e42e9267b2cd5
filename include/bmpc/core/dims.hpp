#pragma once
/// \file
/// \brief `Dims`: the compile-time sizes of one agent, and the TD-MPC2 presets.

#include <array>

namespace bmpc {

/// What the value ensemble estimates (docs/recipes.md): V(z), or Q(z, a) with input [z, a].
enum class ValueInput {
  state,         ///< V(z): BMPC
  state_action,  ///< Q(z, a): TD-MPC2 and the Q-iteration variants
};

/// \brief Every compile-time size of an agent, as one structural value usable as a
/// template argument: `Model<Dims{.obs = 24, .action = 6, .latent = 128}>`.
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
  ValueInput value = ValueInput::state;  ///< V(z) or Q(z, a) ensemble
  int num_policies = 1;    ///< network policies: 1 (A), or 2 (A and B: Variants 1 and 2)

  /// Hidden encoder layers, max(num_enc_layers - 1, 1).
  constexpr int encoder_hidden_layers() const { return num_enc_layers > 1 ? num_enc_layers - 1 : 1; }

  /// Number of fields, as stored in file headers.
  static constexpr int field_count = 11;
  /// The fields' names in declaration order.
  static constexpr std::array<const char*, field_count> field_names{
      "obs", "action", "latent", "mlp", "enc", "num_enc_layers", "num_q", "num_bins", "simnorm_group",
      "q_value", "num_policies"};
  /// The fields' values in declaration order (q_value: 1 for Q(z, a)).
  constexpr std::array<int, field_count> fields() const {
    return {obs, action, latent, mlp, enc, num_enc_layers, num_q, num_bins, simnorm_group,
            value == ValueInput::state_action ? 1 : 0, num_policies};
  }
  /// The Dims of `fields()` values; throws nothing, validate with check_dims at run time.
  static constexpr Dims from_fields(const std::array<int, field_count>& f) {
    return Dims{.obs = f[0], .action = f[1], .latent = f[2], .mlp = f[3], .enc = f[4], .num_enc_layers = f[5],
                .num_q = f[6], .num_bins = f[7], .simnorm_group = f[8],
                .value = f[9] != 0 ? ValueInput::state_action : ValueInput::state, .num_policies = f[10]};
  }
  /// Rows of a value member's input: latent, or latent + action for Q(z, a).
  constexpr int value_input_dim() const { return value == ValueInput::state_action ? latent + action : latent; }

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
  static_assert(D.num_policies == 1 || D.num_policies == 2, "bmpc::Dims: num_policies must be 1 or 2");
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

/// The size the MuJoCo results and the main job use: enc 64, mlp 64, latent 32, so that
/// a 100k-step cartpole-swingup run with the default planning and reanalysis fits an
/// afternoon on two cores (docs/results.md).
template <int Obs, int Action>
inline constexpr Dims PresetCpu{.obs = Obs, .action = Action, .latent = 32, .mlp = 64, .enc = 64};

}  // namespace bmpc
