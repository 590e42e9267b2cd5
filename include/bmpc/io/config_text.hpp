#pragma once
/// \file
/// \brief Configurations as text: `key = value` lines in TOML syntax (dotted keys,
/// numbers with shortest round-trip precision, quoted strings), written and read
/// through each configuration's `visit_fields()`. Checkpoints record their run's
/// configuration this way.

#include <charconv>
#include <cmath>
#include <cstdint>
#include <limits>
#include <map>
#include <string>
#include <string_view>
#include <system_error>
#include <type_traits>

#include "bmpc/core/error.hpp"

namespace bmpc::io {

/// A number as the shortest text that reads back to the same value in its own type
/// (std::to_chars): 3e-07, 0.1f as 0.1, 1/3.0 with all 16 digits.
template <typename T>
std::string shortest_number(T value) {
  char buf[64];
  const auto [end, ec] = std::to_chars(buf, buf + sizeof(buf), value);
  (void)ec;
  return std::string(buf, end);
}

/// A number for TOML: shortest_number, floats with a '.' or an exponent, nan and inf
/// spelt as TOML does.
template <typename T>
std::string format_number(T value) {
  std::string out = shortest_number(value);
  if constexpr (std::is_floating_point_v<T>) {
    if (std::isnan(value)) return "nan";
    if (std::isinf(value)) return value > 0 ? "inf" : "-inf";
    if (out.find_first_of(".e") == std::string::npos) out += ".0";  // a TOML float
  }
  return out;
}

namespace detail {

template <typename E>
concept NamedEnum = std::is_enum_v<E> && requires(E e) { names(e); };

inline std::string quote(std::string_view s) {
  std::string out = "\"";
  for (char c : s) {
    if (c == '"' || c == '\\') out += '\\';
    out += c;
  }
  return out + '"';
}

// Adds a prefix to every field name.
template <typename V>
struct Prefixed {
  V& inner;
  std::string prefix;
  template <typename T>
  void field(std::string_view name, T& value, const char* help) {
    inner.field(prefix + std::string(name), value, help);
  }
};

struct Writer {
  std::string text;
  template <typename T>
  void field(std::string_view name, T& value, const char*) {
    text.append(name).append(" = ");
    if constexpr (std::is_same_v<T, bool>) {
      text += value ? "true" : "false";
    } else if constexpr (std::is_same_v<T, std::string>) {
      text += quote(value);
    } else if constexpr (NamedEnum<T>) {
      text += quote(names(value)[static_cast<std::size_t>(value)]);
    } else {
      text += format_number(value);
    }
    text += '\n';
  }
};

// Parses one value of type T from its text; returns false when it is not one.
template <typename T>
bool parse(std::string_view raw, T& out) {
  if constexpr (std::is_same_v<T, bool>) {
    if (raw == "true") return out = true, true;
    if (raw == "false") return out = false, true;
    return false;
  } else if constexpr (std::is_same_v<T, std::string> || NamedEnum<T>) {
    if (raw.size() < 2 || raw.front() != '"' || raw.back() != '"') return false;
    std::string s;
    for (std::size_t i = 1; i + 1 < raw.size(); ++i) {
      if (raw[i] == '\\' && i + 2 < raw.size()) ++i;
      s += raw[i];
    }
    if constexpr (std::is_same_v<T, std::string>) {
      out = s;
      return true;
    } else {
      const auto all = names(out);
      for (std::size_t i = 0; i < all.size(); ++i) {
        if (s == all[i]) return out = static_cast<T>(i), true;
      }
      return false;
    }
  } else if constexpr (std::is_floating_point_v<T>) {
    if (raw == "nan" || raw == "inf" || raw == "+inf" || raw == "-inf") return false;  // no setting is either
    const char* first = raw.data();
    if (!raw.empty() && raw.front() == '+') ++first;
    const auto [ptr, ec] = std::from_chars(first, raw.data() + raw.size(), out);
    return ec == std::errc() && ptr == raw.data() + raw.size();
  } else {
    const auto [ptr, ec] = std::from_chars(raw.data(), raw.data() + raw.size(), out);
    return ec == std::errc() && ptr == raw.data() + raw.size();
  }
}

struct Reader {
  std::map<std::string, std::string, std::less<>> values;  // key → raw text, removed once read
  std::string source;
  template <typename T>
  void field(std::string_view name, T& value, const char*) {
    const auto it = values.find(name);
    if (it == values.end()) return;  // not given: keeps its value
    T parsed = value;
    if (!parse(it->second, parsed)) {
      throw ConfigError(source + ": '" + std::string(name) + " = " + it->second + "' is not a valid value");
    }
    value = parsed;
    values.erase(it);
  }
};

inline std::string_view trim(std::string_view s) {
  while (!s.empty() && (s.front() == ' ' || s.front() == '\t')) s.remove_prefix(1);
  while (!s.empty() && (s.back() == ' ' || s.back() == '\t' || s.back() == '\r')) s.remove_suffix(1);
  return s;
}

}  // namespace detail

/// Calls `config.visit_fields(v)` with every field name prefixed by `prefix`
/// (nested configurations: "learner.", "planner." …).
template <typename Config, typename V>
void visit_prefixed(Config& config, V& v, std::string prefix) {
  config.visit_fields(detail::Prefixed<V>{v, std::move(prefix)});
}

/// The configuration as `key = value` lines (TOML), in visit_fields order.
template <typename Config>
std::string config_to_text(Config config) {
  detail::Writer w;
  config.visit_fields(w);
  return std::move(w.text);
}

/// What config_from_text does with a key that the configuration does not have.
enum class UnknownKeys {
  reject,  ///< an error: the text is this configuration's
  skip,    ///< passed over: the configuration is a part of the text's (a DeployConfig of an agent's)
};

/// \brief Sets the fields named in `text` (`key = value` lines; blank lines, `#`
/// comments and `[table]` headers, which prefix the keys that follow, are allowed);
/// fields not named keep their values. Throws ConfigError naming `source` and the line
/// for a malformed line, an unknown key (unless `unknown` is skip) or a value of the
/// wrong type, and then leaves `config` as it was.
template <typename Config>
void config_from_text(std::string_view text, Config& config, const std::string& source,
                      UnknownKeys unknown = UnknownKeys::reject) {
  detail::Reader r;
  r.source = source;
  std::string table;
  long line_number = 0;
  while (!text.empty()) {
    const std::size_t end = text.find('\n');
    std::string_view line = text.substr(0, end);
    text = end == std::string_view::npos ? std::string_view() : text.substr(end + 1);
    ++line_number;
    if (const std::size_t hash = line.find('#'); hash != std::string_view::npos && line.find('"') > hash) {
      line = line.substr(0, hash);
    }
    line = detail::trim(line);
    if (line.empty()) continue;
    if (line.front() == '[') {
      if (line.back() != ']') throw ConfigError(source + ": line " + std::to_string(line_number) + " is malformed");
      table = std::string(detail::trim(line.substr(1, line.size() - 2)));
      if (!table.empty()) table += '.';
      continue;
    }
    const std::size_t eq = line.find('=');
    if (eq == std::string_view::npos) {
      throw ConfigError(source + ": line " + std::to_string(line_number) + " is not 'key = value'");
    }
    const std::string key = table + std::string(detail::trim(line.substr(0, eq)));
    if (!r.values.emplace(key, std::string(detail::trim(line.substr(eq + 1)))).second) {
      throw ConfigError(source + ": '" + key + "' is set twice");
    }
  }
  Config parsed = config;
  parsed.visit_fields(r);
  if (unknown == UnknownKeys::reject && !r.values.empty()) {
    throw ConfigError(source + ": unknown setting '" + r.values.begin()->first + "'");
  }
  config = std::move(parsed);
}

}  // namespace bmpc::io
