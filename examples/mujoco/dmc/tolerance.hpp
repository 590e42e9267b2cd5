#pragma once
// dm_control's `tolerance` shaping function: 1 inside [lo, hi], falling off outside it
// over `margin` along one of eight sigmoids, with value `value_at_margin` one margin out.

#include <cmath>
#include <limits>
#include <numbers>
#include <stdexcept>
#include <string>

namespace dmc {

enum class Sigmoid { gaussian, hyperbolic, long_tail, reciprocal, cosine, linear, quadratic, tanh_squared };

struct Bounds {
  double lo = 0.0;
  double hi = 0.0;
};

inline constexpr double kInfinity = std::numeric_limits<double>::infinity();

// s(d; v) for a scaled distance d >= 0, with s(0) = 1 and s(1) = v.
inline double sigmoid(double d, double v, Sigmoid kind) {
  const bool open_v = kind == Sigmoid::cosine || kind == Sigmoid::linear || kind == Sigmoid::quadratic;
  if (!(open_v ? (v >= 0.0 && v < 1.0) : (v > 0.0 && v < 1.0))) {
    throw std::invalid_argument("dmc::tolerance: value_at_margin " + std::to_string(v) +
                                (open_v ? " must be in [0, 1)" : " must be in (0, 1)"));
  }
  switch (kind) {
    case Sigmoid::gaussian: {
      const double k = std::sqrt(-2.0 * std::log(v));
      return std::exp(-0.5 * (d * k) * (d * k));
    }
    case Sigmoid::hyperbolic: return 1.0 / std::cosh(d * std::acosh(1.0 / v));
    case Sigmoid::long_tail: {
      const double k = std::sqrt(1.0 / v - 1.0);
      return 1.0 / (1.0 + (d * k) * (d * k));
    }
    case Sigmoid::reciprocal: return 1.0 / (1.0 + d * (1.0 / v - 1.0));
    case Sigmoid::cosine: {
      const double t = d * std::acos(2.0 * v - 1.0) / std::numbers::pi;
      return t < 1.0 ? (1.0 + std::cos(std::numbers::pi * t)) / 2.0 : 0.0;
    }
    case Sigmoid::linear: {
      const double t = d * (1.0 - v);
      return t < 1.0 ? 1.0 - t : 0.0;
    }
    case Sigmoid::quadratic: {
      const double t = d * std::sqrt(1.0 - v);
      return t < 1.0 ? 1.0 - t * t : 0.0;
    }
    case Sigmoid::tanh_squared: {
      const double th = std::tanh(d * std::atanh(std::sqrt(1.0 - v)));
      return 1.0 - th * th;
    }
  }
  return 0.0;
}

// tol(x; bounds, margin, sigmoid, value_at_margin) with dm_control's defaults.
inline double tolerance(double x, Bounds bounds = {}, double margin = 0.0, Sigmoid kind = Sigmoid::gaussian,
                        double value_at_margin = 0.1) {
  if (bounds.lo > bounds.hi) throw std::invalid_argument("dmc::tolerance: lower bound above upper bound");
  if (margin < 0.0) throw std::invalid_argument("dmc::tolerance: margin must be >= 0");
  if (bounds.lo <= x && x <= bounds.hi) return 1.0;
  if (margin == 0.0) return 0.0;
  const double d = (x < bounds.lo ? bounds.lo - x : x - bounds.hi) / margin;
  return sigmoid(d, value_at_margin, kind);
}

}  // namespace dmc
