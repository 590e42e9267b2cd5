// Configurations as text (the TOML lines checkpoints and run folders record): every
// field written and read back exactly, and malformed text rejected with its line.

#include <catch2/catch.hpp>

#include <set>

#include "bmpc/agent/config.hpp"
#include "bmpc/agent/trainer.hpp"
#include "bmpc/io/config_text.hpp"

using namespace bmpc;
using Catch::Matchers::Contains;

TEST_CASE("every setting is written once and reads back exactly", "[config]") {
  AgentConfig c;
  c.model.discount = 0.987654321;
  c.model.policy.log_std = {-2.5, 0.75};
  c.learner.lr = 1.0 / 3.0;
  c.learner.value_init = ValueInit::reference;
  c.planner.horizon = 5;
  c.reanalyze_horizon = 4;
  c.seed = 18446744073709551615ull;
  c.buffer_capacity = 123456789012;
  const std::string text = io::config_to_text(c);
  AgentConfig back;
  io::config_from_text(text, back, "text");
  CHECK(back == c);
  // Each field once: as many lines as fields, no name twice.
  std::set<std::string> keys;
  long lines = 0;
  for (std::size_t at = 0; at < text.size(); at = text.find('\n', at) + 1, ++lines) {
    keys.insert(text.substr(at, text.find(" = ", at) - at));
  }
  CHECK(keys.size() == static_cast<std::size_t>(lines));
  CHECK_THAT(text, Contains("learner.value_init = \"reference\"\n") && Contains("model.discount = 0.987654321\n") &&
                       Contains("learner.lr = 0.3333333333333333\n") && Contains("planner.num_samples = 512\n"));
}

TEST_CASE("tables, comments and partial files", "[config]") {
  AgentConfig c;
  io::config_from_text("# a run\n[learner]\nlr = 0.001   # faster\n\n[planner]\nhorizon = 4\n[]\nseed = 3\n", c, "f");
  CHECK(c.learner.lr == 0.001);
  CHECK(c.planner.horizon == 4);
  CHECK(c.seed == 3);
  CHECK(c.batch_size == 256);  // not named: unchanged
  TrainerConfig t;
  io::config_from_text("task = \"cartpole-swingup\"\neval_network_policy = false\n", t, "f");
  CHECK(t.task == "cartpole-swingup");
  CHECK_FALSE(t.eval_network_policy);
}

TEST_CASE("a part of a configuration reads from the whole's text", "[config]") {
  AgentConfig c;
  c.model.discount = 0.97;
  c.learner.lr = 0.002;
  c.planner.num_samples = 64;
  const std::string text = io::config_to_text(c);
  DeployConfig part;
  CHECK_THROWS_WITH(io::config_from_text(text, part, "f"), Contains("unknown setting"));
  io::config_from_text(text, part, "f", io::UnknownKeys::skip);
  CHECK(part == c.deploy());
  CHECK_THROWS_WITH(io::config_from_text("model.discount = high\n", part, "f", io::UnknownKeys::skip),
                    Contains("not a valid value"));
}

TEST_CASE("malformed configuration text is rejected with the line and the key", "[config]") {
  AgentConfig c;
  CHECK_THROWS_WITH(io::config_from_text("batch_size = 12\nbatch_sise = 3\n", c, "run.toml"),
                    Contains("run.toml: unknown setting 'batch_sise'"));
  CHECK_THROWS_WITH(io::config_from_text("batch_size = twelve\n", c, "run.toml"),
                    Contains("'batch_size = twelve' is not a valid value"));
  CHECK_THROWS_WITH(io::config_from_text("planner.horizon = 2.5\n", c, "run.toml"), Contains("not a valid value"));
  CHECK_THROWS_WITH(io::config_from_text("learner.lr = nan\n", c, "run.toml"), Contains("not a valid value"));
  CHECK_THROWS_WITH(io::config_from_text("learner.value_init = \"fancy\"\n", c, "run.toml"),
                    Contains("not a valid value"));
  CHECK_THROWS_WITH(io::config_from_text("seed\n", c, "run.toml"), Contains("run.toml: line 1 is not 'key = value'"));
  CHECK_THROWS_WITH(io::config_from_text("seed = 1\nseed = 2\n", c, "run.toml"), Contains("'seed' is set twice"));
  CHECK_THROWS_WITH(io::config_from_text("[planner\n", c, "run.toml"), Contains("line 1 is malformed"));
  CHECK(c == AgentConfig{});  // a rejected text changed nothing it did not read first
}
