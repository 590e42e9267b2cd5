#pragma once
/// \file
/// \brief The library's random number generator: xoshiro256++ with a seedable,
/// serialisable state, so that runs are reproducible bit for bit on every platform
/// (std::normal_distribution is implementation-defined).

#include <array>
#include <cmath>
#include <cstdint>
#include <numbers>

namespace bmpc {

/// \brief xoshiro256++ (Blackman and Vigna, 2019): 256-bit state, period 2^256 - 1,
/// with a jump function for non-overlapping parallel streams. Satisfies
/// std::uniform_random_bit_generator.
class Rng {
 public:
  /// A raw draw: 64 random bits.
  using result_type = std::uint64_t;
  /// The 256-bit state, as four words.
  using State = std::array<std::uint64_t, 4>;

  /// Seeds the state with splitmix64, as the generator's authors recommend.
  explicit Rng(std::uint64_t seed = 0) noexcept { this->seed(seed); }

  /// Reseeds the state with splitmix64 from `seed`, as the constructor does.
  void seed(std::uint64_t seed) noexcept {
    for (auto& word : state_) word = splitmix64(seed);
  }

  /// Smallest raw draw, 0.
  static constexpr result_type min() noexcept { return 0; }
  /// Largest raw draw, 2^64 - 1.
  static constexpr result_type max() noexcept { return ~result_type{0}; }

  /// The next raw draw; advances the state by one step.
  result_type operator()() noexcept {
    const std::uint64_t result = rotl(state_[0] + state_[3], 23) + state_[0];
    const std::uint64_t t = state_[1] << 17;
    state_[2] ^= state_[0];
    state_[3] ^= state_[1];
    state_[1] ^= state_[2];
    state_[0] ^= state_[3];
    state_[2] ^= t;
    state_[3] = rotl(state_[3], 45);
    return result;
  }

  /// Uniform double in [0, 1) with 53 random bits.
  double uniform() noexcept { return static_cast<double>((*this)() >> 11) * 0x1.0p-53; }

  /// Uniform double in (0, 1]: safe to take the logarithm of.
  double uniform_open0() noexcept {
    return static_cast<double>(((*this)() >> 11) + 1) * 0x1.0p-53;
  }

  /// Uniform integer in [0, n) by Lemire's multiply-shift (bias below 2^-64 · n).
  std::uint64_t below(std::uint64_t n) noexcept {
    __extension__ using Wide = unsigned __int128;
    return static_cast<std::uint64_t>((static_cast<Wide>((*this)()) * n) >> 64);
  }

  /// Standard normal sample. Box-Muller, one value per call; fill_normal is faster.
  double normal() noexcept {
    const double r = std::sqrt(-2.0 * std::log(uniform_open0()));
    return r * std::cos(2.0 * std::numbers::pi * uniform());
  }

  /// Fills out[0..n) with standard normal samples (Box-Muller, both values of a pair).
  template <typename Scalar>
  void fill_normal(Scalar* out, long n) noexcept {
    long i = 0;
    for (; i + 1 < n; i += 2) {
      const double r = std::sqrt(-2.0 * std::log(uniform_open0()));
      const double angle = 2.0 * std::numbers::pi * uniform();
      out[i] = static_cast<Scalar>(r * std::cos(angle));
      out[i + 1] = static_cast<Scalar>(r * std::sin(angle));
    }
    if (i < n) out[i] = static_cast<Scalar>(normal());
  }

  /// Advances the state by 2^128 steps: call k times to get the k-th parallel stream.
  void jump() noexcept {
    constexpr std::uint64_t kJump[] = {0x180ec6d33cfd0aba, 0xd5a61266f0c9392c,
                                       0xa9582618e03fc9aa, 0x39abdc4529b1661c};
    State acc{};
    for (std::uint64_t word : kJump) {
      for (int b = 0; b < 64; ++b) {
        if (word & (std::uint64_t{1} << b)) {
          for (int k = 0; k < 4; ++k) acc[k] ^= state_[k];
        }
        (*this)();
      }
    }
    state_ = acc;
  }

  /// The current state, e.g. to save in a checkpoint.
  const State& state() const noexcept { return state_; }
  /// Restores a state returned by state().
  void set_state(const State& state) noexcept { state_ = state; }

  /// Equal when the states are equal.
  friend bool operator==(const Rng&, const Rng&) = default;

 private:
  static constexpr std::uint64_t rotl(std::uint64_t x, int k) noexcept {
    return (x << k) | (x >> (64 - k));
  }
  static constexpr std::uint64_t splitmix64(std::uint64_t& x) noexcept {
    std::uint64_t z = (x += 0x9e3779b97f4a7c15);
    z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9;
    z = (z ^ (z >> 27)) * 0x94d049bb133111eb;
    return z ^ (z >> 31);
  }

  State state_{};
};

}  // namespace bmpc
