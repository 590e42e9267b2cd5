#pragma once
// Learning tests over a few seeds. A build is deterministic per CPU model and kernel,
// so one seed's run is one draw of the random stream, and another CPU draws another: a
// learning test asks that most of a few seeds learn, not that one stream does.

#include <cstdint>
#include <ostream>
#include <sstream>
#include <string>

namespace bmpc::test {

/// What the seeds of a learning test gave: how many passed, how many ran, a line each.
struct SeedVotes {
  int passed = 0;
  int runs = 0;
  std::string log;
};

/// Runs `run(seed, out)` for the seeds 1, 2, …, `seeds` until `needed` of them passed
/// (or too few are left to get there). `run` returns whether its seed passed and writes
/// what it measured to `out`, for the test's INFO.
template <typename Run>
SeedVotes run_seeds(int needed, int seeds, Run&& run) {
  SeedVotes votes;
  for (int seed = 1; seed <= seeds && votes.passed < needed && votes.passed + (seeds - seed + 1) >= needed; ++seed) {
    std::ostringstream line;
    line << "seed " << seed << ": ";
    const bool ok = run(static_cast<std::uint64_t>(seed), static_cast<std::ostream&>(line));
    line << (ok ? " (passed)" : " (failed)") << "\n";
    votes.passed += ok ? 1 : 0;
    ++votes.runs;
    votes.log += line.str();
  }
  return votes;
}

}  // namespace bmpc::test
