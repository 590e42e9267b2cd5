#pragma once
// bmpc-eval's results: per-episode returns of each policy with mean, standard deviation
// and 95 % confidence interval, printed and written as CSV or JSON.

#include <bmpc/io/config_text.hpp>
#include <bmpc/io/file.hpp>
#include <bmpc/math/statistics.hpp>

#include <Eigen/Core>
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

namespace programs {

struct PolicyReturns {
  std::string policy;  // "mpc" or "network"
  std::vector<double> returns;
};

// fp32 and bf16 plans from the same observations and draws (bmpc-eval --bf16-agreement).
struct PlanAgreement {
  long steps = 0;                  // plans compared
  long close = 0;                  // of them, plans whose every action is within `tolerance`
  double tolerance = 0.05;
  double largest_difference = 0;   // the mean over steps of max_i |a_i(bf16) - a_i(fp32)|
  double value_difference = 0;     // the mean of |G(bf16) - G(fp32)| / max(|G(fp32)|, 1)

  void add(const Eigen::Ref<const Eigen::VectorXf>& a16, const Eigen::Ref<const Eigen::VectorXf>& a32, float v16,
           float v32) {
    const double largest = (a16 - a32).cwiseAbs().maxCoeff();
    ++steps;
    close += largest <= tolerance ? 1 : 0;
    largest_difference += (largest - largest_difference) / static_cast<double>(steps);
    const double value = std::abs(double{v16} - v32) / std::max(1.0, std::abs(double{v32}));
    value_difference += (value - value_difference) / static_cast<double>(steps);
  }
};

struct EvalReport {
  std::string checkpoint, task, preset, precision;
  long step = -1;  // the training step the file was written at (-1: not recorded)
  long seed = 1;
  std::vector<PolicyReturns> policies;
  std::optional<PlanAgreement> agreement;
};

inline void print_returns(const char* name, const std::vector<double>& returns) {
  std::printf("%s: returns", name);
  for (std::size_t i = 0; i < returns.size(); ++i) std::printf("%s %.1f", i == 0 ? "" : ",", returns[i]);
  const bmpc::Summary s = bmpc::summarize(returns);
  std::printf("\n%s: mean %.1f, std %.1f, 95%% CI [%.1f, %.1f] over %d episodes\n", name, s.mean, s.std, s.ci_low,
              s.ci_high, s.n);
}

namespace detail {
inline std::string json_string(const std::string& s) {
  std::string out = "\"";
  for (char c : s) {
    if (c == '"' || c == '\\') {
      out += '\\';
      out += c;
    } else if (static_cast<unsigned char>(c) < 0x20) {
      char buf[8];
      std::snprintf(buf, sizeof(buf), "\\u%04x", c);
      out += buf;
    } else {
      out += c;
    }
  }
  return out + '"';
}
}  // namespace detail

// The report as CSV (one row per episode and policy) or JSON (by the file's extension:
// .json, otherwise CSV), numbers with shortest round-trip precision; written atomically.
inline void write_report(const EvalReport& r, const std::filesystem::path& path) {
  using bmpc::io::shortest_number;
  std::string text;
  if (path.extension() == ".json") {
    text = "{\n  \"checkpoint\": " + detail::json_string(r.checkpoint) + ",\n  \"task\": " + detail::json_string(r.task) +
           ",\n  \"preset\": " + detail::json_string(r.preset) + ",\n  \"precision\": " +
           detail::json_string(r.precision) + ",\n  \"step\": " + std::to_string(r.step) +
           ",\n  \"seed\": " + std::to_string(r.seed) + ",\n  \"policies\": {";
    for (std::size_t p = 0; p < r.policies.size(); ++p) {
      const auto& policy = r.policies[p];
      const bmpc::Summary s = bmpc::summarize(policy.returns);
      text += (p == 0 ? "\n    " : ",\n    ") + detail::json_string(policy.policy) + ": {\"returns\": [";
      for (std::size_t i = 0; i < policy.returns.size(); ++i) text += (i == 0 ? "" : ", ") + shortest_number(policy.returns[i]);
      text += "], \"mean\": " + shortest_number(s.mean) + ", \"std\": " + shortest_number(s.std) +
              ", \"ci95\": [" + shortest_number(s.ci_low) + ", " + shortest_number(s.ci_high) + "]}";
    }
    text += "\n  }";
    if (r.agreement) {
      const PlanAgreement& a = *r.agreement;
      text += ",\n  \"bf16_agreement\": {\"steps\": " + std::to_string(a.steps) + ", \"close\": " +
              std::to_string(a.close) + ", \"tolerance\": " + shortest_number(a.tolerance) +
              ", \"mean_largest_action_difference\": " + shortest_number(a.largest_difference) +
              ", \"mean_relative_value_difference\": " + shortest_number(a.value_difference) + "}";
    }
    text += "\n}\n";
  } else {
    text = "policy,episode,return\n";
    for (const auto& policy : r.policies) {
      for (std::size_t i = 0; i < policy.returns.size(); ++i) {
        text += policy.policy + ',' + std::to_string(i) + ',' + shortest_number(policy.returns[i]) + '\n';
      }
    }
  }
  bmpc::io::write_file_atomically(path, "bmpc-eval", text);
}

}  // namespace programs
