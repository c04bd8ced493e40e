#pragma once
// ChildProcess: a program a test starts (a gateway, an emulator), its stdout on a pipe read a
// line at a time within a deadline, its exit status read when it is stopped. What a launcher
// makes of the lines (a port, a pty) and whether its exit fails the test is the launcher's
// (gateway_process.hpp, the emulator tests'). stderr and stdin are the test's own. The pipe is
// not inherited by the children started after it. Not thread-safe: one thread's.
//
// Deadlines are taken as given: the caller scales them (time_scale.hpp).

#include <sys/types.h>

#include <chrono>
#include <optional>
#include <string>
#include <vector>

namespace braccio::testing {

class ChildProcess {
 public:
  /// Starts `args[0]` with `args`; throws std::runtime_error if it cannot (an executable that
  /// is missing shows as a child that exits 127 before printing anything).
  explicit ChildProcess(const std::vector<std::string>& args);
  /// Stops a child still running: SIGTERM, then SIGKILL if it has not exited 2 s later.
  ~ChildProcess();
  ChildProcess(const ChildProcess&) = delete;
  ChildProcess& operator=(const ChildProcess&) = delete;

  pid_t pid() const { return pid_; }

  /// The next line it prints, without its '\n', waited for until `timeout` passes; nullopt if
  /// none was finished by then or its stdout closed first (stdout_closed() says which), with
  /// what it printed of the line in unfinished_line().
  std::optional<std::string> read_line(std::chrono::milliseconds timeout);
  bool stdout_closed() const { return stdout_closed_; }
  const std::string& unfinished_line() const { return line_; }

  /// Sends `signo` and waits up to `timeout` for the exit: its exit status, or -1 if it did
  /// not exit normally (a signal ended it) or not within `timeout`, when it may still run.
  int stop(int signo, std::chrono::milliseconds timeout);
  /// Whether it has not been seen to exit and still runs.
  bool alive() const;
  bool exited() const { return exited_; }
  /// SIGKILL, and reaped; nothing if it exited already.
  void kill_now();

 private:
  pid_t pid_ = -1;
  int stdout_fd_ = -1;
  bool stdout_closed_ = false;
  bool exited_ = false;
  std::string line_;  // the line being read
};

}  // namespace braccio::testing
