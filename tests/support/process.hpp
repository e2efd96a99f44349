#pragma once
// Running the project's programs from tests.

#include <string>

namespace comand::test {

struct CommandResult {
  int status = -1;  // exit status, -1 when killed by a signal or not started
  std::string out;  // stdout and stderr, interleaved
};

// Runs `command` through /bin/sh with stderr folded into stdout.
[[nodiscard]] CommandResult run_command(const std::string& command);

}  // namespace comand::test
