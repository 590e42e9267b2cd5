#pragma once
/// \file
/// \brief What a component says about each block of its state (docs/design.md,
/// "State"). Every stateful component (inference model, learner, planner, agent,
/// trainer) has
///
/// \code
/// template <typename V> void visit_state(V&& v);        // and a const overload
/// \endcode
///
/// which calls `v.tensor(name, span, check, kind)` for each block of numbers and
/// `v.generator(name, rng)` for each random generator. The visitors themselves (the
/// finiteness check, the last good state, checkpoint save and load) are in
/// bmpc/io/state.hpp and bmpc/io/checkpoint.hpp; a component needs only this header.

#include <cstddef>
#include <span>

namespace bmpc {

/// What the values of a state entry must satisfy; checked when a checkpoint is loaded.
enum class Check {
  finite,        ///< every value finite
  non_negative,  ///< finite and ≥ 0 (Adam's second moments)
  positive,      ///< finite and > 0 (running scales)
  count,         ///< an integer in [0, 2^53] (steps, counters)
  flag,          ///< 0 or 1
  any,           ///< any value, NaN included; its owner checks what the values mean (replay records)
};

/// What an entry is to the rest of the library.
enum class Kind {
  trainable,    ///< weights, optimiser moments and steps, scales: the last good state
  bookkeeping,  ///< counters, warm starts and the like
};

namespace state {

/// A span over a dense Eigen object or block with unit stride (const for const objects).
template <typename E>
auto span(E&& e) noexcept {
  return std::span(e.data(), static_cast<std::size_t>(e.size()));
}

/// A span over one value.
template <typename T>
std::span<T> one(T& x) noexcept {
  return std::span<T>(&x, 1);
}

}  // namespace state
}  // namespace bmpc
