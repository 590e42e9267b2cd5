#pragma once
// Reading the golden reference files (tests/data/*_tiny.json) and comparing with them.
// Arrays are {"shape": [...], "data": [...]} in row-major order; the tolerance rule is
// |a - b| <= rtol |b| + atol max|b| elementwise.

#include <catch2/catch.hpp>

#include <Eigen/Core>
#include <fstream>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#ifndef BMPC_GOLDEN_FILE
#error "BMPC_GOLDEN_FILE must name the golden reference file"
#endif

namespace bmpc::test {

using Json = nlohmann::json;

/// The reference file at `path`, parsed once.
inline Json read_golden(const char* path) {
  std::ifstream in(path);
  if (!in) throw std::runtime_error(std::string("cannot open golden file ") + path);
  return Json::parse(in);
}

/// tests/data/bmpc_tiny.json: one BMPC update.
inline const Json& golden() {
  static const Json data = read_golden(BMPC_GOLDEN_FILE);
  return data;
}

#ifdef BMPC_TDMPC2_GOLDEN_FILE
/// tests/data/tdmpc2_tiny.json: one TD-MPC2 update (tools/golden/tdmpc2_tiny.py).
inline const Json& tdmpc2_golden() {
  static const Json data = read_golden(BMPC_TDMPC2_GOLDEN_FILE);
  return data;
}
#endif

/// A golden array: its shape and row-major data.
struct Array {
  std::vector<long> shape;
  std::vector<double> data;

  long size() const { return static_cast<long>(data.size()); }
  /// The row-major [rows, cols] data as a column-major rows × cols matrix.
  Eigen::MatrixXd matrix(long rows, long cols) const {
    REQUIRE(rows * cols == size());
    return Eigen::Map<const Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>>(
        data.data(), rows, cols);
  }
  /// Activations [..., B, F] read as F × (... · B): samples as columns, no copy needed.
  Eigen::MatrixXd batch() const {
    const long features = shape.empty() ? 1 : shape.back();
    return Eigen::Map<const Eigen::MatrixXd>(data.data(), features, size() / features);
  }
  double scalar() const {
    REQUIRE(size() == 1);
    return data[0];
  }
};

inline Array array(const Json& node) {
  Array a;
  if (node.is_number()) {
    a.data = {node.get<double>()};
    return a;
  }
  a.shape = node.at("shape").get<std::vector<long>>();
  a.data = node.at("data").get<std::vector<double>>();
  return a;
}

/// Compares `actual` (any Eigen object, same memory order as expected.batch() or a
/// flat vector) with the golden array elementwise.
template <typename Derived>
void check_close(const std::string& what, const Eigen::DenseBase<Derived>& actual, const Array& expected,
                 double rtol = 1e-9, double atol = 1e-12) {
  INFO(what);
  REQUIRE(actual.size() == expected.size());
  const Eigen::MatrixXd a = actual.derived().template cast<double>();
  const Eigen::Map<const Eigen::VectorXd> b(expected.data.data(), expected.size());
  const Eigen::Map<const Eigen::VectorXd> av(a.data(), a.size());
  const double scale = b.cwiseAbs().maxCoeff();
  double worst = 0.0;
  long worst_at = 0;
  for (long i = 0; i < b.size(); ++i) {
    const double excess = std::abs(av[i] - b[i]) - (rtol * std::abs(b[i]) + atol * scale);
    if (excess > worst || i == 0) {
      worst = excess;
      worst_at = i;
    }
  }
  INFO("worst entry " << worst_at << ": got " << av[worst_at] << ", expected " << b[worst_at]);
  CHECK(worst <= 0.0);
}

template <typename Derived>
void check_close(const std::string& what, const Eigen::DenseBase<Derived>& actual, const Json& expected,
                 double rtol = 1e-9, double atol = 1e-12) {
  check_close(what, actual, array(expected), rtol, atol);
}

inline void check_scalar(const std::string& what, double actual, const Json& expected,
                         double rtol = 1e-9) {
  Eigen::Matrix<double, 1, 1> a;
  a << actual;
  check_close(what, a, array(expected), rtol, 0.0);
}

}  // namespace bmpc::test
