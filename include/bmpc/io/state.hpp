#pragma once
/// \file
/// \brief The visitors over a component's state (docs/design.md, "State"): whether its
/// values obey their rules, whether the trainable ones are finite, and the last good
/// state's copy and restore. Checkpoint save and load (bmpc/io/checkpoint.hpp) are
/// visitors too; what a component hands them is bmpc/core/state_entry.hpp's.

#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstring>
#include <span>
#include <string_view>
#include <type_traits>
#include <vector>

#include "bmpc/core/macros.hpp"
#include "bmpc/core/state_entry.hpp"
#include "bmpc/math/random.hpp"

namespace bmpc::state {

/// Largest count a state entry may hold: beyond 2^53 it cannot come from a run.
inline constexpr std::int64_t max_count = std::int64_t{1} << 53;

/// Whether `values` satisfy `check`; `why` names the rule broken otherwise.
template <typename T>
bool satisfies(std::span<const T> values, Check check, const char** why = nullptr) noexcept {
  auto fail = [&](const char* reason) {
    if (why != nullptr) *why = reason;
    return false;
  };
  for (const T x : values) {
    if constexpr (std::is_floating_point_v<T>) {
      if (check == Check::any) continue;
      if (!std::isfinite(x)) return fail("a value is not finite");
      if (check == Check::non_negative && x < 0) return fail("a value is negative");
      if (check == Check::positive && !(x > 0)) return fail("a value is not positive");
      if (check == Check::count || check == Check::flag) return fail("a count is stored as a real number");
    } else {
      if (check == Check::count && (x < 0 || x > max_count)) return fail("a count is negative or out of range");
      if (check == Check::flag && x != 0 && x != 1) return fail("a flag is neither 0 nor 1");
      if (check == Check::positive && !(x > 0)) return fail("a value is not positive");
      if (check == Check::non_negative && x < 0) return fail("a value is negative");
    }
  }
  return true;
}

/// Whether a generator state can be a valid xoshiro256++ state (not all zero).
inline bool valid_generator(const Rng::State& s) noexcept { return (s[0] | s[1] | s[2] | s[3]) != 0; }

/// \brief Visitor: whether every trainable floating-point value is finite.
struct AllFinite {
  bool finite = true;  ///< false once a non-finite trainable value was seen

  /// Reads one entry.
  template <typename T>
  void tensor(std::string_view, std::span<T> values, Check, Kind kind) noexcept {
    if constexpr (std::is_floating_point_v<std::remove_const_t<T>>) {
      if (kind != Kind::trainable || !finite) return;
      for (const auto x : values) {
        if (!std::isfinite(x)) {
          finite = false;
          return;
        }
      }
    }
  }
  /// Generators are not trainable state.
  void generator(std::string_view, const Rng&) noexcept {}
};

/// Whether every trainable floating-point value of `components` is finite.
template <typename... C>
bool all_finite(const C&... components) noexcept {
  AllFinite v;
  (components.visit_state(v), ...);
  return v.finite;
}

/// \brief A copy of the trainable entries of some components (the last good state):
/// capture() copies them in, restore() copies them back. Allocates on the first
/// capture only.
class Snapshot {
 public:
  /// Copies every trainable entry of `components` (visited in this order).
  template <typename... C>
  void capture(const C&... components) {
    Capture v{blocks_, 0};
    (components.visit_state(v), ...);
    BMPC_ASSERT(v.next == blocks_.size(), "Snapshot: the components' entries changed");
    captured_ = true;
  }
  /// Copies the captured values back into `components` (visited in the same order).
  template <typename... C>
  void restore(C&... components) const noexcept {
    BMPC_ASSERT(captured_, "Snapshot::restore before capture");
    Restore v{blocks_, 0};
    (components.visit_state(v), ...);
  }
  /// Whether capture() was called.
  bool captured() const noexcept { return captured_; }

 private:
  struct Capture {
    std::vector<std::vector<std::byte>>& blocks;
    std::size_t next;
    template <typename T>
    void tensor(std::string_view, std::span<T> values, Check, Kind kind) {
      if (kind != Kind::trainable) return;
      if (next == blocks.size()) blocks.emplace_back();
      auto& block = blocks[next++];
      block.resize(values.size_bytes());
      if (!values.empty()) std::memcpy(block.data(), values.data(), values.size_bytes());
    }
    void generator(std::string_view, const Rng&) noexcept {}
  };
  struct Restore {
    const std::vector<std::vector<std::byte>>& blocks;
    std::size_t next;
    template <typename T>
    void tensor(std::string_view, std::span<T> values, Check, Kind kind) noexcept {
      if constexpr (!std::is_const_v<T>) {
        if (kind != Kind::trainable) return;
        const auto& block = blocks[next++];
        BMPC_ASSERT(block.size() == values.size_bytes(), "Snapshot: an entry changed size");
        if (!values.empty()) std::memcpy(values.data(), block.data(), block.size());
      }
    }
    void generator(std::string_view, Rng&) noexcept {}
  };

  std::vector<std::vector<std::byte>> blocks_;
  bool captured_ = false;
};

}  // namespace bmpc::state
