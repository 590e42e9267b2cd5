#pragma once
/// \file
/// \brief Discrete regression (docs/algorithm.md §1.5): symlog / symexp, two-hot encoding over a
/// uniform support in symlog space, decoding, and the soft cross-entropy with its
/// gradient. Logits are batches of `Bins` rows × one column per sample.

#include <Eigen/Core>
#include <algorithm>
#include <cmath>
#include <limits>
#include <type_traits>

#include "bmpc/core/error.hpp"
#include "bmpc/core/macros.hpp"

namespace bmpc {

/// symlog(x) = sign(x) · log(1 + |x|) (log1p keeps small |x| exact).
template <typename S>
S symlog(S x) noexcept {
  return std::copysign(std::log1p(std::abs(x)), x);
}

/// symexp(y) = sign(y) · (exp|y| - 1), the inverse of symlog.
template <typename S>
S symexp(S y) noexcept {
  return std::copysign(std::expm1(std::abs(y)), y);
}

/// \brief Two-hot regression over `Bins` support points vmin + i · bin_size in symlog
/// space (docs/algorithm.md §1.5: 101 bins on [-10, 10], bin size 0.2).
/// \tparam Bins number of support points (at least 2)
template <int Bins>
class TwoHot {
  static_assert(Bins >= 2, "bmpc::TwoHot<Bins>: at least two bins are needed");

 public:
  static constexpr int num_bins = Bins;  ///< number of support points

  /// \brief A two-hot code: weight 1 - upper_weight at `lower`, upper_weight at `upper`.
  /// \tparam S scalar type of the weight
  template <typename S>
  struct Code {
    int lower;  ///< index of the lower support point, in [0, Bins)
    int upper;  ///< (lower + 1) mod Bins
    S upper_weight;  ///< weight of `upper`, the fractional position above `lower`
  };

  /// Support on [vmin, vmax] in symlog space; throws ConfigError unless finite vmin < vmax.
  explicit TwoHot(double vmin = -10.0, double vmax = 10.0) : vmin_(vmin), vmax_(vmax) {
    if (!(vmin < vmax) || !std::isfinite(vmin) || !std::isfinite(vmax)) {
      throw ConfigError("TwoHot: the support needs finite vmin < vmax");
    }
    for (int i = 0; i < Bins; ++i) {
      padded_double_(i) = vmin_ + i * bin_size();
      padded_float_(i) = static_cast<float>(padded_double_(i));
    }
  }

  /// The first support point (symlog space).
  double vmin() const noexcept { return vmin_; }
  /// The last support point (symlog space).
  double vmax() const noexcept { return vmax_; }
  /// Spacing of the support, (vmax - vmin) / (Bins - 1).
  double bin_size() const noexcept { return (vmax_ - vmin_) / (Bins - 1); }
  /// Support point i, vmin + i · bin_size (in symlog space).
  template <typename S>
  S support(int i) const noexcept {
    return static_cast<S>(vmin_ + i * bin_size());
  }

  /// s = clamp(symlog(x), vmin, vmax), u = (s - vmin) / bin_size, k = ⌊u⌋, f = u - k.
  template <typename S>
  Code<S> encode(S x) const noexcept {
    const S s = std::clamp(symlog(x), static_cast<S>(vmin_), static_cast<S>(vmax_));
    const S u = (s - static_cast<S>(vmin_)) / static_cast<S>(bin_size());
    // Clamped before the conversion: a NaN target (an update about to be skipped)
    // must not reach the float-to-int cast, which is undefined for it.
    const S lower = std::floor(u);
    const int k = lower >= S(1) ? (lower < S(Bins - 1) ? static_cast<int>(lower) : Bins - 1) : 0;
    return {k, (k + 1) % Bins, u - static_cast<S>(k)};
  }

  /// symexp(Σ softmax(logits) · support) for one column of logits.
  template <typename Col>
  BMPC_FLATTEN typename Col::Scalar decode(const Col& logits) const noexcept {
    using S = typename Col::Scalar;
    S max;
    const auto e = shifted_exp(logits, max);
    return symexp((e * padded_support<S>()).sum() / e.sum());
  }

  /// Decodes every column: out(0, j) = decode(logits.col(j)) up to rounding. Runs 16
  /// columns at a time with one column per vector lane (the block of logits transposed),
  /// so the maximum and both sums are elementwise over the bins, with no padding and no
  /// reduction across a register; the last cols % 16 columns go through decode.
  template <typename Logits, typename Out>
  BMPC_FLATTEN void decode_batch(const Logits& logits, Out&& out) const noexcept {
    using S = typename Logits::Scalar;
    using Lanes = Eigen::Array<S, kLanes, 1>;
    const Eigen::Index n = logits.cols();
    Eigen::Index j = 0;
    for (; j + kLanes <= n; j += kLanes) {
      const Eigen::Matrix<S, kLanes, Bins> t = logits.template middleCols<kLanes>(j).transpose();
      Lanes m = t.col(0).array();
      for (int i = 1; i < Bins; ++i) m = m.max(t.col(i).array());
      Lanes total = Lanes::Zero();
      Lanes weighted = Lanes::Zero();
      for (int i = 0; i < Bins; ++i) {
        const Lanes e = (t.col(i).array() - m).exp();
        total += e;
        weighted += e * padded_support<S>()(i);
      }
      const Lanes mean = weighted / total;
      for (int c = 0; c < kLanes; ++c) out(0, j + c) = symexp(mean(c));
    }
    for (; j < n; ++j) out(0, j) = decode(logits.col(j));
  }

  /// The support points as a Bins × 1 array expression (float or double).
  template <typename S>
  auto support_array() const noexcept {
    static_assert(std::is_same_v<S, float> || std::is_same_v<S, double>,
                  "bmpc::TwoHot: scalars are float or double");
    return padded_support<S>().template head<Bins>();
  }

  /// ∂decode/∂logits for one column: symexp'(m) · softmax ⊙ (support - m),
  /// m = Σ softmax · support, symexp'(m) = exp|m|.
  template <typename Col, typename Grad>
  BMPC_FLATTEN void decode_gradient(const Col& logits, Grad&& grad) const noexcept {
    using S = typename Col::Scalar;
    S max;
    const auto e = shifted_exp(logits, max);
    const Eigen::Array<S, kPadded, 1> softmax = e / e.sum();
    const S m = (softmax * padded_support<S>()).sum();
    grad.array() = std::exp(std::abs(m)) * softmax.template head<Bins>() * (support_array<S>() - m);
  }

  /// Soft cross-entropy -Σ two_hot(target) · log_softmax(logits) for one column; when
  /// `grad` is given, writes ∂loss/∂logits = softmax - two_hot(target) into it.
  template <typename Col, typename Grad>
  BMPC_FLATTEN typename Col::Scalar cross_entropy(const Col& logits, typename Col::Scalar target,
                                                  Grad* grad) const noexcept {
    using S = typename Col::Scalar;
    const Code<S> code = encode(target);
    S max;
    const auto e = shifted_exp(logits, max);
    const S sum = e.sum();
    const S log_sum = max + std::log(sum);
    const S lower_w = S(1) - code.upper_weight;
    const S loss = -(lower_w * (logits(code.lower) - log_sum) +
                     code.upper_weight * (logits(code.upper) - log_sum));
    if (grad != nullptr) {
      grad->array() = e.template head<Bins>() / sum;
      (*grad)(code.lower) -= lower_w;
      (*grad)(code.upper) -= code.upper_weight;
    }
    return loss;
  }

  /// The soft cross-entropy of one column of logits, without the gradient.
  template <typename Col>
  typename Col::Scalar cross_entropy(const Col& logits, typename Col::Scalar target) const noexcept {
    return cross_entropy(logits, target, static_cast<Eigen::Matrix<typename Col::Scalar, Bins, 1>*>(nullptr));
  }

 private:
  // Bins rounded up to a multiple of 16: whole packets of AVX-512, AVX and SSE.
  static constexpr int kPadded = (Bins + 15) / 16 * 16;
  // Columns decode_batch decodes together: one AVX-512 packet of floats, two of AVX.
  static constexpr int kLanes = 16;

  // exp(logit - max) of a column, padded to whole vector registers (a compile-time size
  // of 101 runs on quarter-width packets), the exponential inlined (callers are
  // BMPC_FLATTEN); `max` is the column's largest logit. The pad's logits are the lowest
  // value, so its exponentials round to 0 beside the maximum's 1.
  template <typename Col>
  static Eigen::Array<typename Col::Scalar, kPadded, 1> shifted_exp(const Col& logits,
                                                                   typename Col::Scalar& max) noexcept {
    using S = typename Col::Scalar;
    Eigen::Array<S, kPadded, 1> x;
    x.template head<Bins>() = logits.array();
    x.template tail<kPadded - Bins>().setConstant(std::numeric_limits<S>::lowest());
    max = x.maxCoeff();
    return (x - max).exp();
  }

  // The support points, padded with zeros to kPadded (the one copy of the support).
  template <typename S>
  const Eigen::Array<S, kPadded, 1>& padded_support() const noexcept {
    if constexpr (std::is_same_v<S, float>) {
      return padded_float_;
    } else {
      return padded_double_;
    }
  }

  double vmin_;
  double vmax_;
  Eigen::Array<double, kPadded, 1> padded_double_ = Eigen::Array<double, kPadded, 1>::Zero();
  Eigen::Array<float, kPadded, 1> padded_float_ = Eigen::Array<float, kPadded, 1>::Zero();
};

}  // namespace bmpc
