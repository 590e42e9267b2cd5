#pragma once
/// \file
/// \brief The precision of the inference products: fp32, or bf16 (nn/bf16.hpp).

#include <array>

namespace bmpc::nn {

/// The precision of an inference forward's products.
enum class Precision {
  fp32,  ///< fp32 weights and activations (the default)
  bf16,  ///< bf16 weights and product inputs, fp32 sums (nn/bf16.hpp)
};

/// The configuration files' names of the precisions.
constexpr std::array<const char*, 2> names(Precision) { return {"fp32", "bf16"}; }

}  // namespace bmpc::nn
