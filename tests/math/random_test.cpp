// The generator: reproducibility, streams and distribution moments.

#include <catch2/catch.hpp>
#include <algorithm>
#include <array>
#include <vector>

#include "bmpc/math/random.hpp"

using bmpc::Rng;
using Catch::Matchers::WithinAbs;

TEST_CASE("Rng is reproducible from a seed and from a saved state", "[math][rng]") {
  Rng a(123), b(123), c(124);
  for (int i = 0; i < 10; ++i) {
    const auto x = a();
    CHECK(x == b());
    CHECK(x != c());
  }
  const Rng::State saved = a.state();
  const double u = a.uniform();
  Rng d;
  d.set_state(saved);
  CHECK(d.uniform() == u);
}

TEST_CASE("jumped streams do not repeat the parent stream", "[math][rng]") {
  Rng parent(5);
  Rng child = parent;
  child.jump();
  std::vector<std::uint64_t> first;
  for (int i = 0; i < 1000; ++i) first.push_back(parent());
  for (int i = 0; i < 1000; ++i) {
    CHECK(std::find(first.begin(), first.end(), child()) == first.end());
  }
}

TEST_CASE("uniform, below and normal have the right moments", "[math][rng]") {
  Rng rng(77);
  const int n = 400000;
  double su = 0, snorm = 0, snorm2 = 0;
  std::vector<float> buffer(n);
  rng.fill_normal(buffer.data(), n);
  std::array<int, 5> counts{};
  for (int i = 0; i < n; ++i) {
    const double u = rng.uniform();
    REQUIRE(u >= 0.0);
    REQUIRE(u < 1.0);
    su += u;
    snorm += buffer[i];
    snorm2 += static_cast<double>(buffer[i]) * buffer[i];
    ++counts[rng.below(5)];
  }
  CHECK_THAT(su / n, WithinAbs(0.5, 2e-3));
  CHECK_THAT(snorm / n, WithinAbs(0.0, 5e-3));
  CHECK_THAT(snorm2 / n, WithinAbs(1.0, 1e-2));
  for (int k : counts) CHECK_THAT(k / double(n), WithinAbs(0.2, 5e-3));
  CHECK(rng.uniform_open0() > 0.0);
}
