#pragma once
// Checks that a configuration is rejected with a sentence that names the problem.

#include <catch2/catch.hpp>

#include "bmpc/core/error.hpp"

namespace bmpc::test {

/// Applies `mutate` to `base` (a default `Config` unless given) and expects validate()
/// to throw a ConfigError whose message contains `fragment`.
template <typename Config, typename Mutate>
void check_rejects(Mutate mutate, const char* fragment, const Config& base = Config{}) {
  Config c = base;
  mutate(c);
  try {
    c.validate();
    FAIL("accepted: " << fragment);
  } catch (const ConfigError& e) {
    CHECK_THAT(e.what(), Catch::Matchers::Contains(fragment));
  }
}

}  // namespace bmpc::test
