#pragma once

// Helpers for tests that run a program as a user would: its exit code and everything it printed.

#include <sys/wait.h>

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>

namespace kappa::test_support {

struct Outcome {
  int exit_code = -1;  ///< -1: killed by a signal, or the command could not be started
  std::string output;  ///< stdout and stderr, interleaved as printed
};

/// Runs `command` through the shell with stderr merged into stdout.
inline Outcome RunCommand(const std::string& command) {
  Outcome run;
  FILE* pipe = popen((command + " 2>&1").c_str(), "r");
  if (pipe == nullptr) return run;
  char buffer[4096];
  while (size_t n = fread(buffer, 1, sizeof buffer, pipe)) run.output.append(buffer, n);
  const int status = pclose(pipe);
  run.exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  return run;
}

/// The whole content of a file ("" if it cannot be read).
inline std::string ReadFile(const std::filesystem::path& path) {
  std::ifstream in(path);
  std::stringstream text;
  text << in.rdbuf();
  return text.str();
}

}  // namespace kappa::test_support
