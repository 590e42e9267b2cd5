#pragma once
/// \file
/// \brief `ModelArena<D, T>`: the parts of a model arena (encoder | dynamics | reward |
/// value₀ … value_{q−1}) by name, over parameters or over their gradient, which share the
/// layout (docs/design.md, "Storage").

#include <type_traits>

#include "bmpc/model/model.hpp"
#include "bmpc/nn/tensor.hpp"

namespace bmpc::learn {

/// \brief Named views of one model arena's parts.
/// \tparam D the sizes
/// \tparam T the scalar type, const for a read-only view
template <Dims D, typename T>
class ModelArena {
  using Layout = Model<D, std::remove_const_t<T>>;

 public:
  /// Views the arena starting at `base`.
  explicit ModelArena(T* base) noexcept : base_(base) {}
  /// Views `arena`, which must hold a model arena.
  template <typename Arena>
  explicit ModelArena(Arena& arena) noexcept : base_(arena.data()) {}

  T* encoder() const noexcept { return base_ + Layout::encoder_offset; }    ///< the encoder's part
  T* dynamics() const noexcept { return base_ + Layout::dynamics_offset; }  ///< the dynamics' part
  T* reward() const noexcept { return base_ + Layout::reward_offset; }      ///< the reward net's part
  /// Value member q's part, 0 ≤ q < num_q.
  T* value(int q) const noexcept { return base_ + Layout::value_offset + q * Layout::Value::param_count; }

 private:
  T* base_;
};

}  // namespace bmpc::learn
