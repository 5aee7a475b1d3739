#pragma once

// Helpers for tests that run a program as a user would: its exit code and everything it printed.

#include <sys/wait.h>
#include <unistd.h>

#include <cerrno>
#include <csignal>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <functional>
#include <sstream>
#include <string>
#include <vector>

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

struct SignalledOutcome {
  int exit_code = -1;    ///< -1: it did not exit normally (see term_signal)
  int term_signal = 0;   ///< the signal that ended it, if one did
  bool sent = false;     ///< `trigger` appeared (and the signal was sent)
  std::string output;    ///< stdout and stderr, interleaved as printed
};

/// Runs `argv` (argv[0] a path; no shell) with stdout and stderr into one pipe, and calls `on_trigger` with
/// its pid once, as soon as its output contains `trigger`; then reads to the end and waits for it. The child
/// starts with SIGINT and SIGTERM at their default actions (a test runner may have them ignored).
inline SignalledOutcome RunWithTrigger(const std::vector<std::string>& argv, const std::string& trigger,
                                       const std::function<void(pid_t)>& on_trigger) {
  SignalledOutcome run;
  // Everything the child needs is made before fork: after it, the child only makes async-signal-safe calls.
  std::vector<char*> args;
  for (const auto& a : argv) args.push_back(const_cast<char*>(a.c_str()));
  args.push_back(nullptr);
  int fds[2];
  if (pipe(fds) != 0) return run;
  const pid_t pid = fork();
  if (pid < 0) {
    close(fds[0]);
    close(fds[1]);
    return run;
  }
  if (pid == 0) {
    ::signal(SIGINT, SIG_DFL);
    ::signal(SIGTERM, SIG_DFL);
    sigset_t none;
    sigemptyset(&none);
    sigprocmask(SIG_SETMASK, &none, nullptr);
    dup2(fds[1], STDOUT_FILENO);
    dup2(fds[1], STDERR_FILENO);
    close(fds[0]);
    close(fds[1]);
    execv(args[0], args.data());
    _exit(127);
  }
  close(fds[1]);
  char buffer[4096];
  while (true) {
    const ssize_t n = read(fds[0], buffer, sizeof buffer);
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) break;
    run.output.append(buffer, static_cast<size_t>(n));
    if (!run.sent && run.output.find(trigger) != std::string::npos) {
      on_trigger(pid);
      run.sent = true;
    }
  }
  close(fds[0]);
  int status = 0;
  pid_t waited = 0;
  while ((waited = waitpid(pid, &status, 0)) < 0 && errno == EINTR) {
  }
  if (waited != pid) return run;  // exit_code stays -1
  if (WIFEXITED(status)) run.exit_code = WEXITSTATUS(status);
  if (WIFSIGNALED(status)) run.term_signal = WTERMSIG(status);
  return run;
}

/// RunWithTrigger that sends `signals`, one after the other, when `trigger` appears.
inline SignalledOutcome RunAndSignal(const std::vector<std::string>& argv, const std::string& trigger,
                                     const std::vector<int>& signals) {
  return RunWithTrigger(argv, trigger, [&](pid_t pid) {
    for (int signal : signals) kill(pid, signal);
  });
}

/// The whole content of a file ("" if it cannot be read).
inline std::string ReadFile(const std::filesystem::path& path) {
  std::ifstream in(path);
  std::stringstream text;
  text << in.rdbuf();
  return text.str();
}

}  // namespace kappa::test_support
