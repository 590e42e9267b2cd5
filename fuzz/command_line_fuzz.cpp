// libFuzzer target: the command lines of bmpc-train and bmpc-eval and the configuration
// text that checkpoints record. The first byte picks one; the rest is the text (for a
// command line, one argument per line). A command line is either accepted, with every
// value in its range, or rejected with CLI11's ParseError and a message; configuration
// text is either read or rejected with a ConfigError that names the source.

#include <cstdint>
#include <sstream>
#include <string>
#include <vector>

#include <bmpc/agent/config.hpp>
#include <bmpc/io/config_text.hpp>
#include <cstring>

#include "programs/cli.hpp"

namespace {

std::vector<std::string> arguments(const std::string& text) {
  std::vector<std::string> args;
  std::istringstream in(text);
  for (std::string line; std::getline(in, line);) args.push_back(line);
  return {args.rbegin(), args.rend()};  // CLI11 takes them last first
}

void check(bool ok) {
  if (!ok) __builtin_trap();
}

// Parses `text` with `app`; false (and a message checked) when CLI11 rejects it.
bool parse(CLI::App& app, const std::string& text) {
  auto args = arguments(text);
  try {
    app.parse(args);
    return true;
  } catch (const CLI::ParseError& e) {
    check(e.get_exit_code() == 0 || !std::string(e.what()).empty());
    return false;
  }
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  if (size == 0) return 0;
  const std::string text(reinterpret_cast<const char*>(data) + 1, size - 1);
  switch (data[0] % 3) {
    case 0: {
      programs::TrainOptions o;
      bool list = false;
      CLI::App app{"bmpc-train"};
      programs::add_train_options(app, o, list);
      if (!parse(app, text)) return 0;
      check(o.steps > 0 && o.seed >= 0 && o.threads >= 1 && o.threads <= 256 && o.eval_every > 0 &&
            o.eval_episodes >= 0 && o.checkpoint_every >= 0 && o.seed_steps >= -1);
      check(o.stop_at == -1 || o.stop_at >= 0);
      break;
    }
    case 1: {
      programs::EvalOptions o;
      CLI::App app{"bmpc-eval"};
      programs::add_eval_options(app, o);
      if (!parse(app, text)) return 0;
      check(o.episodes > 0 && o.threads >= 1 && o.threads <= 256 && !o.checkpoint.empty());
      break;
    }
    default: {
      bmpc::AgentConfig c;
      try {
        bmpc::io::config_from_text(text, c, "fuzz");
      } catch (const bmpc::ConfigError& e) {
        check(std::strncmp(e.what(), "fuzz: ", 6) == 0);
        return 0;
      }
      // Read: what it says writes back and reads again to the same configuration.
      bmpc::AgentConfig again;
      bmpc::io::config_from_text(bmpc::io::config_to_text(c), again, "again");
      check(again == c);
      break;
    }
  }
  return 0;
}
