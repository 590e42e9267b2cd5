#pragma once
// Central finite differences and the relative error used by every gradient check.

#include <Eigen/Core>
#include <algorithm>
#include <cmath>

#include "bmpc/math/random.hpp"

namespace bmpc::test {

/// dL/dx by central differences: `loss()` reads the values x points at.
template <typename Loss>
Eigen::VectorXd numerical_gradient(Loss&& loss, double* x, Eigen::Index n, double h = 1e-6) {
  Eigen::VectorXd grad(n);
  for (Eigen::Index i = 0; i < n; ++i) {
    const double saved = x[i];
    x[i] = saved + h;
    const double up = loss();
    x[i] = saved - h;
    const double down = loss();
    x[i] = saved;
    grad[i] = (up - down) / (2.0 * h);
  }
  return grad;
}

/// ‖a - b‖ / ‖a + b‖ (0 when both are 0): scale-free, as mlpack's gradient checks.
inline double relative_error(const Eigen::Ref<const Eigen::VectorXd>& a,
                             const Eigen::Ref<const Eigen::VectorXd>& b) {
  const double denom = (a + b).norm();
  return denom == 0.0 ? (a - b).norm() : (a - b).norm() / denom;
}

/// Fills a block of scalars with N(mean, std²) samples.
template <typename Derived>
void fill_normal(Eigen::DenseBase<Derived>& m, Rng& rng, double std = 1.0, double mean = 0.0) {
  for (Eigen::Index j = 0; j < m.cols(); ++j) {
    for (Eigen::Index i = 0; i < m.rows(); ++i) {
      m(i, j) = static_cast<typename Derived::Scalar>(mean + std * rng.normal());
    }
  }
}

}  // namespace bmpc::test
