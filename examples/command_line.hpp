#pragma once
// The command line of every example program and their one exit-code convention
// (docs/mujoco.md): 0 done (also after --help or --version), 1 an error while running
// (its message on stderr), 2 a command line that is not valid (CLI11's message), 128 + N
// a training run stopped by signal N with a checkpoint.

#include <CLI/CLI.hpp>

namespace examples {

inline constexpr int kExitError = 1;
inline constexpr int kExitUsage = 2;

// Parses the command line; returns -1 to go on, or the exit code: 0 after --help or
// --version, kExitUsage for a command line that is not valid, with CLI11's message.
inline int parse_command_line(CLI::App& app, int argc, char** argv) {
  try {
    app.parse(argc, argv);
    return -1;
  } catch (const CLI::ParseError& e) {
    return app.exit(e) == 0 ? 0 : kExitUsage;
  }
}

}  // namespace examples
